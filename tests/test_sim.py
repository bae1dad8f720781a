from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from uavrel.cli import app
from uavrel.experiment import Experiment
from uavrel.graph.problem import compile_problem
from uavrel.scenario import load_scenario, parse_scenario
from uavrel.schemes.assembly import centralized_problem, centralized_solve
from uavrel.sim import InProcessExecutor

SCEN = Path(__file__).resolve().parents[1] / "scenarios"


def test_quickstart_ripple_pbm_converges_end_to_end(quickstart, tmp_path: Path) -> None:
    r = CliRunner().invoke(app, ["sim", str(SCEN / "quickstart.yaml"), "--out", str(tmp_path / "run"), "-q"])
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["converged"] and s["scheme"] == "ripple" and s["model"] == "pbm"
    assert s["rmse_t_m"] < 5.0 and s["rmse_r_deg"] < 5.0
    assert s["packets"]["init_total"] == s["n_initialised"]
    for f in ("scenario.yaml", "truth.json", "measurements.json", "trace/scheduler.jsonl"):
        assert (tmp_path / "run" / f).exists()
    assert {"distance", "detection", "common_view"} <= set(s["edges"])
    # nothing already written is lost: the same --out is refused
    again = CliRunner().invoke(app, ["sim", str(SCEN / "quickstart.yaml"), "--out", str(tmp_path / "run"), "-q"])
    assert again.exit_code != 0


@pytest.mark.parametrize("scheme", ["ripple", "parallel", "sequential"])
def test_same_seed_same_final_states(quickstart, scheme: str) -> None:
    a = InProcessExecutor(quickstart, scheme=scheme).run()
    b = InProcessExecutor(quickstart, scheme=scheme).run()
    assert set(a.states) == set(b.states)
    for i in a.states:
        assert np.array_equal(a.states[i].t, b.states[i].t) and np.array_equal(a.states[i].R, b.states[i].R)
    count = lambda rec: sum(1 for e in rec.events if e["ev"] == "sent")  # noqa: E731
    assert count(a) == count(b)


@pytest.mark.parametrize("name", ["quickstart", "paper-5", "paper-10", "paper-20",
                                  pytest.param("paper-100", marks=pytest.mark.slow),
                                  pytest.param("lattice-100", marks=pytest.mark.slow)])
def test_centralized_from_lti_reaches_the_optimum_from_truth(name: str) -> None:
    s = load_scenario(SCEN / f"{name}.yaml")
    exp = Experiment(s)
    rec = exp.centralized()
    solved = set(rec.centralized.states) | {1}
    from_truth = centralized_solve(s, exp.suite, {i: exp.truth[i] for i in solved})
    assert rec.centralized.cost == pytest.approx(from_truth.cost, rel=1e-6)


def test_loss_is_traced_and_schemes_still_stop() -> None:
    s = load_scenario(SCEN / "quickstart.yaml", ["network.loss=0.1"])
    rec = InProcessExecutor(s).run()
    drops = [e for e in rec.events if e["ev"] == "drop"]
    # the link model's two causes, traced as a swarm's agents trace them
    assert {e["cause"] for e in drops} == {"loss", "out_of_range"}
    assert all(r != "running" for r in rec.stop_reasons.values())


def test_observability_flags_a_node_with_ranges_only() -> None:
    from uavrel.observability import analyse
    s = parse_scenario({"n_uavs": 6, "formation": {"box_m": [150, 150], "heading_spread_deg": 180},
                        "sensors": {"detection": {"enabled": False}, "common_view": {"enabled": False},
                                    "camera": {"fx": 300, "fy": 300}}})
    exp = Experiment(s)
    truth = exp.truth
    p, _ = centralized_problem(s, exp.suite, set(truth))
    obs = analyse(compile_problem(p), p.free, truth)
    assert set(obs.rotation_undetermined) == set(p.free)      # ranges say nothing about rotations


def test_well_determined_is_the_determined_set_within_tighter_limits() -> None:
    from uavrel.observability import WELL_POS_STD_M, WELL_ROT_STD_DEG, Observability
    obs = Observability((4,), (), {2: 1.0, 3: 7.0, 4: 90.0, 5: 2.0}, {2: 1.0, 3: 1.0, 4: 1.0, 5: 40.0})
    assert obs.determined([2, 3, 4, 5]) == [2, 3, 5]
    assert WELL_ROT_STD_DEG < 7.0 and WELL_POS_STD_M < 40.0
    assert obs.well_determined([2, 3, 4, 5]) == [2]
    assert obs.to_dict()["well_pos_std_m"] == WELL_POS_STD_M


def test_stop_patience_needs_consecutive_settled_rounds() -> None:
    """With stop_patience=2 a node stops only after two rounds in a row whose local-objective
    change was under the threshold (the paper's rule, patience 1, stops at the first)."""
    tol = 1e-3
    s = load_scenario(SCEN / "quickstart.yaml", [f"estimation.stop_rel_tol={tol}", "estimation.stop_patience=2"])
    rec = InProcessExecutor(s, scheme="parallel").run()
    assert rec.converged
    costs: dict[int, list[float]] = {}
    for e in rec.events:
        if e["ev"] == "state" and e["kind"] == "iterate":
            costs.setdefault(e["uav"], []).append(e["cost"])
    stopped = [i for i, r in rec.stop_reasons.items() if r == "threshold"]
    assert stopped
    for i in stopped:
        c = costs[i]
        assert len(c) >= 3
        assert all(abs(a - b) <= tol * b + s.estimation.stop_abs_tol for a, b in zip(c[-3:-1], c[-2:])), (i, c)
