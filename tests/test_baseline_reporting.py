"""How a DGS / ASAPP run reports itself: the measurements each UAV iterates on (they keep no local
graph), and ASAPP's step against its bound in one line for the run rather than one per UAV."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from uavrel.cli import app
from uavrel.report import run_table, step_notes

SYNTH = Path(__file__).resolve().parents[1] / "scenarios" / "synthetic-quickstart.yaml"


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, dict]:
    out = {}
    for scheme in ("asapp", "dgs"):
        d = tmp_path_factory.mktemp(scheme) / "run"
        r = CliRunner().invoke(app, ["sim", str(SYNTH), "--scheme", scheme, "-q", "--out", str(d)])
        assert r.exit_code in (0, 1), r.output
        out[scheme] = json.loads((d / "summary.json").read_text())
    return out


@pytest.mark.parametrize("scheme", ["asapp", "dgs"])
def test_a_baseline_counts_the_measurements_touching_each_uav(runs, scheme) -> None:
    s = runs[scheme]
    assert sum(s["edges"].values()) > 0
    row = next(r for r in run_table(s).rows if r[0].startswith("measurements"))
    assert row[0] == "measurements touching each UAV: range / detect / view"


def test_asapps_step_above_its_bound_is_one_line_for_the_run(runs) -> None:
    s = runs["asapp"]
    b = s["asapp_step_over_bound"]          # the published step 5e-4 on these measurements
    assert 1 <= b["uavs"] <= s["n_uavs"] - 1 and b["of"] == s["n_uavs"]   # the root never steps
    assert 1.0 < b["min_ratio"] <= b["max_ratio"]
    lines = [n for n in run_table(s).notes if "Lipschitz" in n]
    assert lines == step_notes(s) and len(lines) == 1 and f"on {b['uavs']} of {b['of']} UAVs" in lines[0]
    assert "asapp_step_over_bound" not in runs["dgs"] and not step_notes(runs["dgs"])
