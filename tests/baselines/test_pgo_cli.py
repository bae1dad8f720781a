"""``uavrel pgo``: the three schemes on tinyGrid3D, --json keys, one-line errors."""

from __future__ import annotations

import json

import pytest
from g2o_data import IN_REPO
from typer.testing import CliRunner

from uavrel.cli import app

TINY = IN_REPO / "tinyGrid3D.g2o"


@pytest.fixture(scope="module")
def runner():
    return CliRunner()


@pytest.mark.parametrize("scheme", ["dgs", "asapp", "centralized"])
def test_json_has_the_promised_fields(runner, scheme):
    r = runner.invoke(app, ["pgo", str(TINY), "--robots", "3", "--scheme", scheme, "--json", "--duration", "0.2"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    for k in ("cost", "iterations", "packets_per_robot", "virtual_time_ms"):
        assert k in d
    assert d["cost"] > 0 and d["virtual_time_ms"] > 0
    if scheme != "centralized":
        assert d["packets_per_robot"] > 1


def test_centralized_is_best_and_dgs_is_not_below_it(runner):
    out = {}
    for s in ("dgs", "centralized"):
        r = runner.invoke(app, ["pgo", str(TINY), "--robots", "3", "--scheme", s, "--json"])
        out[s] = json.loads(r.output)["cost"]
    assert out["centralized"] <= out["dgs"] * (1 + 1e-9)


def test_text_output(runner):
    r = runner.invoke(app, ["pgo", str(TINY), "--robots", "2"])
    assert r.exit_code == 0 and "cost f (SE-Sync)" in r.output and "virtual time" in r.output
    assert "ASAPP stopped" not in r.output
    assert "DGS stopped        rotation after " in r.output and "(threshold)" in r.output
    capped = runner.invoke(app, ["pgo", str(TINY), "--robots", "2", "--max-sweeps", "3"])
    assert "rotation after 3 sweeps (--max-sweeps), pose after 3 sweeps (--max-sweeps)" in capped.output


def test_text_output_says_why_asapp_stopped(runner):
    r = runner.invoke(app, ["pgo", str(TINY), "--robots", "3", "--scheme", "asapp", "--duration", "0.2"])
    assert r.exit_code == 0, r.output
    assert "ASAPP stopped      after 0.2 virtual s: --duration 0.2 s of ASAPP's clock ran out" in r.output
    far = runner.invoke(app, ["pgo", str(TINY), "--robots", "3", "--scheme", "asapp", "--duration", "5",
                              "--stop-at-cost", "1e9", "--check", "0.05"])
    assert "after 0.05 virtual s: the monitor's scoring reached --stop-at-cost 1e+09" in far.output


@pytest.mark.parametrize("args,msg", [(["missing.g2o"], "no such file"),
                                      ([str(TINY), "--robots", "0"], "--robots 0"),
                                      ([str(TINY), "--scheme", "nope"], "unknown scheme")])
def test_bad_input_is_one_line_and_exit_2(args, msg):
    import subprocess
    import sys
    p = subprocess.run([sys.executable, "-m", "uavrel.cli", "pgo", *args], capture_output=True, text=True)
    assert p.returncode == 2 and msg in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_a_file_without_a_graph_is_named_in_its_error(tmp_path):
    import subprocess
    import sys
    empty = tmp_path / "empty.g2o"
    empty.write_text("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n")
    p = subprocess.run([sys.executable, "-m", "uavrel.cli", "pgo", str(empty), "--robots", "1"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip() == f"error: {empty}: the pose graph has no edges"
    bad = subprocess.run([sys.executable, "-m", "uavrel.cli", "pgo", str(TINY), "--eta-r", "-1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and str(TINY) not in bad.stderr and "-1" in bad.stderr


def test_progress_prints_each_scoring_to_stderr_and_json_stays_one_object(runner):
    r = runner.invoke(app, ["pgo", str(TINY), "--robots", "3", "--scheme", "asapp", "--json", "--duration", "0.3",
                            "--check", "0.1", "--progress"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    lines = r.stderr.splitlines()
    assert [ln.split(" virtual s")[0] for ln in lines] == ["ASAPP 0.1", "ASAPP 0.2"]
    # the lines are the monitor's scorings, which --progress turns on without a target
    assert [float(ln.rsplit("= ", 1)[1]) for ln in lines] == pytest.approx([c[1] for c in d["detail"]["checks"]], rel=1e-8)
    assert d["detail"]["stop"] == "duration"


def test_fast_forward_gives_the_explicit_run(runner):
    args = ["pgo", str(TINY), "--robots", "3", "--eta-r", "1e-10", "--eta-p", "1e-10", "--max-sweeps", "20000", "--json"]
    slow = json.loads(runner.invoke(app, args).stdout)
    fast = json.loads(runner.invoke(app, [*args, "--fast-forward"]).stdout)
    assert fast["iterations"] == slow["iterations"] and fast["packets_per_robot"] == slow["packets_per_robot"]
    assert fast["detail"]["pose_converged"] and fast["cost"] == pytest.approx(slow["cost"], rel=1e-12)
    import subprocess
    import sys
    bad = subprocess.run([sys.executable, "-m", "uavrel.cli", *args, "--fast-forward", "--gamma", "1.5"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.strip() == "error: fast_forward True (needs Gauss-Seidel with relaxation 1)"
