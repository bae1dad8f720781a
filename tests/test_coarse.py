"""The two-level correction (schemes/coarse.py, schemes/sync.py) and the variants of issue 5.

* the convergecast + broadcast deliver exactly the global coarse system and step that one
  in-memory global problem gives at the same states;
* a candidate step that would raise the global cost is rejected, and nobody moves;
* variant runs are deterministic; every UAV sends at most two sync packets per cycle.
Quickstart-sized (7 UAVs) so the file runs in seconds.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from uavrel.graph.problem import Problem, compile_problem
from uavrel.lie import Pose
from uavrel.scenario import load_scenario
from uavrel.schemes.coarse import CoarseController, CoarseSums, apply_coarse, coarse_basis, coarse_system, pack_system
from uavrel.schemes.sync import SYNC_DOWN, SYNC_UP, reference_decision
from uavrel.schemes.variants import VARIANTS, variant_overrides, with_variant
from uavrel.sensors.suite import SensorSuite
from uavrel.sim import InProcessExecutor

from swarm_helpers import QUICKSTART

OV = ["n_uavs=7", "estimation.max_rounds=15"]


def _executor(variant: str = "coarse") -> InProcessExecutor:
    s = with_variant(load_scenario(QUICKSTART, OV), variant)
    ex = InProcessExecutor(s, SensorSuite(s))
    ex.run_lti()
    return ex


def _global_problem(ex: InProcessExecutor):
    """One problem holding every edge some UAV owns (the distributed global cost), movers free."""
    movers = sorted(i for i, n in ex.nodes.items() if n.sync.mover)
    ranges, dets, cvs = {}, {}, {}
    for i in movers:
        cp = ex.nodes[i].sync._owned()
        if cp is None:
            continue
        ms = cp.problem.measurements
        ranges.update({(m.i, m.j): m for m in ms.ranges})
        dets.update({(m.i, m.j): m for m in ms.detections})
        cvs.update({(m.i, m.j): m for m in ms.common_views})
    from uavrel.graph.measurements import MeasurementSet
    ms = MeasurementSet(list(ranges.values()), list(dets.values()), list(cvs.values()))
    p = Problem(free=tuple(movers), fixed=frozenset({1}), measurements=ms, camera=ex.suite.camera,
                robust=ex.nodes[1].cfg.robust)
    return compile_problem(p), movers


def _step_until(ex: InProcessExecutor, pred):
    """Run phases until ``pred(phase)`` holds for the next phase; return it (not yet run)."""
    phase = ex._pending
    while phase is not None and not pred(phase):
        ex._phase(phase)
        phase = ex.planner.next_phase()
    return phase


def test_coarse_basis_is_the_derivative_of_the_step():
    rng = np.random.default_rng(3)
    p = Pose(apply_coarse(Pose.identity(), rng.normal(size=6) * 0.3).R, rng.normal(size=3) * 30)
    xi = rng.normal(size=6) * 1e-6
    q = apply_coarse(p, xi)
    from uavrel.lie import so3_log
    d = np.concatenate([so3_log(p.R.T @ q.R), q.t - p.t])
    assert np.allclose(d, coarse_basis(p) @ xi, atol=1e-10)


def test_convergecast_delivers_the_exact_global_step():
    ex = _executor("coarse")
    cp, movers = _global_problem(ex)
    root = ex.nodes[1]
    checked = 0
    for _ in range(3):       # three cycles: the first has no candidate, the later ones test one
        phase = _step_until(ex, lambda ph: ph.kind == SYNC_DOWN and 1 in ph.active)
        assert phase is not None
        states = {i: ex.nodes[i].pose for i in movers}
        states[1] = Pose.identity()
        ref_ctrl = copy.deepcopy(root.sync.ctrl)
        ref = reference_decision(cp, states, root.sync.cand, ref_ctrl)
        got = root.sync.acc
        assert got.n == len(movers)
        assert np.allclose(got.at_x, coarse_system(cp, states), rtol=1e-9, atol=1e-9)
        ex._phase(phase)
        ex._pending = ex.planner.next_phase()
        d = root.sync.down
        assert d.accept == ref.accept and d.stop == ref.stop
        assert np.allclose(d.xi, ref.xi, rtol=1e-8, atol=1e-12)
        # the broadcast reaches every mover with the same candidate
        phase = _step_until(ex, lambda ph: ph.kind not in (SYNC_UP, SYNC_DOWN))
        for i in movers:
            assert np.array_equal(ex.nodes[i].sync.cand, np.array(d.xi)), i
        checked += 1
        ex._pending = phase
    assert checked == 3


def test_a_step_that_raises_the_cost_is_rejected_and_nobody_moves():
    c = CoarseController()
    c.cand = np.full(6, 0.01)
    lam = c.lam
    up = CoarseSums(3, pack_system(10.0, np.ones(6), np.eye(6)), 3, pack_system(12.0, np.ones(6), np.eye(6)))
    d = c.decide(up)
    assert not d.accept and c.lam > lam and d.cost == 10.0
    c.cand = np.full(6, 0.01)
    down = CoarseSums(3, pack_system(10.0, np.ones(6), np.eye(6)), 3, pack_system(9.0, -0.01 * np.ones(6), np.eye(6)))
    d = c.decide(down)
    assert d.accept and d.cost == 9.0      # the next step comes from the system at the accepted states
    assert np.allclose(d.xi, np.linalg.solve(np.eye(6) * (1 + c.lam), 0.01 * np.ones(6)))
    c.cand = np.full(6, 0.01)      # lost packets: the candidate was costed over fewer UAVs -> no accept
    assert not c.decide(CoarseSums(3, pack_system(10.0), 2, pack_system(1.0))).accept

    # in a run: plant a large bad candidate (0.3 rad) in every UAV; the cycle rejects it
    ex = _executor("coarse")
    phase = _step_until(ex, lambda ph: ph.kind == SYNC_UP)
    bad = np.array([0.3, 0.0, 0.0, 0.0, 0.3, 0.0])
    for n in ex.nodes.values():
        n.sync.cand = bad.copy()
    ex.nodes[1].sync.ctrl.cand = bad.copy()
    before = {i: n.pose for i, n in ex.nodes.items() if n.pose is not None}
    ex._pending = phase
    _step_until(ex, lambda ph: ph.kind not in (SYNC_UP, SYNC_DOWN))
    assert ex.nodes[1].sync.down.accept is False
    for i, p in before.items():
        assert np.allclose(ex.nodes[i].pose.t, p.t) and np.allclose(ex.nodes[i].pose.R, p.R), i


@pytest.mark.parametrize("variant", ["coarse+polish", "gstop"])
def test_variants_are_deterministic_and_send_at_most_two_sync_packets_per_cycle(variant):
    runs = []
    for _ in range(2):
        ex = _executor(variant)
        ex.run_iterations()
        runs.append(ex.record)
    a, b = runs
    assert set(a.states) == set(b.states)
    for i in a.states:
        assert np.array_equal(a.states[i].t, b.states[i].t) and np.array_equal(a.states[i].R, b.states[i].R)
    pk = lambda r: sorted((e["uav"], e["type"], e["phase"], e["bytes"]) for e in r.events if e["ev"] == "sent")  # noqa: E731
    assert pk(a) == pk(b)
    sync_phases = {e["phase"]: e["kind"] for e in a.events if e["ev"] == "phase"}
    cycles = a.sync
    assert cycles and all(d["n"] > 0 for d in cycles)
    per_uav: dict[int, int] = {}
    for e in a.events:
        if e["ev"] == "sent" and e["type"] in ("cup", "cdown"):
            assert sync_phases[e["phase"]] in (SYNC_UP, SYNC_DOWN)
            per_uav[e["uav"]] = per_uav.get(e["uav"], 0) + 1
    assert per_uav and max(per_uav.values()) <= 2 * len(cycles)
    assert a.converged and cycles[-1]["stop"]       # the global rule ended the run


def test_variant_names_and_overrides():
    s = load_scenario(QUICKSTART)
    for name in VARIANTS:
        v = with_variant(s, name)
        assert v.estimation.model_dump() != s.estimation.model_dump()
        assert load_scenario(QUICKSTART, variant_overrides(name)).estimation == v.estimation
    with pytest.raises(ValueError):
        with_variant(s, "nope")
