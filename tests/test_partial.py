"""``uavrel report`` on an interrupted run (uavrel/partial.py): what the trace holds, marked partial,
instead of refusing for lack of summary.json."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarm_helpers import finish, kill_run, start
from uavrel.partial import partial_summary
from uavrel.report import ReportError, RunEvents, _events, make_report

ROOT = Path(__file__).resolve().parents[1]
SYNTH = ROOT / "scenarios" / "synthetic-quickstart.yaml"


@pytest.fixture(scope="module")
def finished(synthetic_sim_run: Path) -> Path:
    return synthetic_sim_run


def test_the_trace_of_a_finished_run_gives_its_summary_figures(finished: Path) -> None:
    """The partial figures come from the same functions as the summary: on a whole trace they agree."""
    s = json.loads((finished / "summary.json").read_text())
    p = partial_summary(finished, json.loads((finished / "truth.json").read_text()), _events(finished))
    assert p["partial"] and p["packets"] == s["packets"] and p["bytes"] == s["bytes"] and p["drops"] == s["drops"]
    assert p["rounds"] == s["rounds"] and p["n_initialised"] == s["n_initialised"]
    assert p["virtual_time_ms"] == pytest.approx(s["virtual_time_ms"])
    assert p["lti_virtual_time_ms"] == pytest.approx(s["lti_virtual_time_ms"])
    assert p["rmse_all"]["n"] == s["rmse_all"]["n"]
    for k in ("rmse_t_m", "rmse_r_deg"):
        assert p["rmse_all"][k] == pytest.approx(s["rmse_all"][k], rel=1e-9)


def test_the_lazily_read_trace_gives_the_same_partial_summary_as_the_list(finished: Path) -> None:
    """``uavrel report`` hands the partial summary a reader that re-reads the files on each pass
    (a long run's records do not fit in memory): the figures equal those from the records' list."""
    truth = json.loads((finished / "truth.json").read_text())
    assert partial_summary(finished, truth, RunEvents(finished)) == partial_summary(finished, truth, _events(finished))


def test_a_directory_whose_run_never_started_is_one_line(finished: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    (run / "summary.json").unlink()
    for p in (run / "trace").glob("*.jsonl"):
        p.write_text("")
    with pytest.raises(ReportError, match="stopped before its first phase"):
        make_report(run, plots=False)


def _interrupt_swarm(out: Path) -> subprocess.CompletedProcess:
    """``uavrel swarm up``, Ctrl-C (SIGINT to the launcher) once its first iteration phase is
    traced; the launcher stops its children (on a failure here, every recorded one is killed)."""
    p = start(["swarm", "up", str(SYNTH), "--out", str(out), "-q"])
    trace = out / "trace" / "scheduler.jsonl"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and p.poll() is None:
            if trace.exists() and '"kind":"iterate"' in trace.read_text():
                break
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
    except BaseException:
        kill_run(p, out)
        raise
    return finish(p, 120.0, out)


def test_report_on_an_interrupted_swarm_says_what_it_got_through(tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = _interrupt_swarm(out)
    assert r.returncode == 130 and "interrupted" in r.stderr, (r.returncode, r.stderr)
    assert not (out / "summary.json").exists()          # what the launcher leaves on Ctrl-C
    env = {**os.environ, "COLUMNS": "100"}
    rep = subprocess.run([sys.executable, "-m", "uavrel.cli", "report", str(out)], capture_output=True, text=True,
                         timeout=300, cwd=ROOT, env=env)
    assert rep.returncode == 0, rep.stderr
    text = rep.stdout
    assert text.lstrip().startswith("PARTIAL (interrupted, no summary.json)")
    assert "reached" in text and "phase " in text and "(iterate)" in text
    assert "interrupted (SIGINT)" in text
    assert "error over the 10 UAVs with an estimate" in text
    assert "partial: the figures cover the run up to its interruption" in " ".join(text.split())
    assert {Path(line.split("plot: ")[1]).name for line in text.splitlines() if line.startswith("plot: ")} == {
        "convergence.png", "packets_per_uav.png", "topology.png", "latency.png"}
