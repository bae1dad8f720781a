"""Shared helpers of the real-process swarm tests: run the CLI in a subprocess, bounded."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from uavrel.faults import our_process_alive
from uavrel.lie import Pose, geodesic_deg
from uavrel.rundir import read_traces
from uavrel.trace import read_trace

ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
QUICKSTART = Path(__file__).resolve().parents[1] / "scenarios" / "quickstart.yaml"
SCENARIOS = QUICKSTART.parent


def start(args: list[str], sigint_ignored: bool = False) -> subprocess.Popen:
    """Start ``python -m uavrel.cli ARGS`` in its own process group (``sigint_ignored``: with
    SIGINT ignored from the start, as a non-interactive shell starts its ``&`` jobs)."""
    pre = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if sigint_ignored else None
    return subprocess.Popen([sys.executable, "-m", "uavrel.cli", *args], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=pre)


def run_pids(run: Path) -> dict[str, int]:
    """The PIDs a launcher recorded for ``run``: its agents (the scheduler's register events) and
    its scheduler (sched.json). Empty while nothing is recorded yet."""
    out: dict[str, int] = {}
    trace = run / "trace" / "scheduler.jsonl"
    if trace.exists():
        out.update({f"uav-{e['uav']:03d}": e["pid"] for e in read_trace(trace) if e.get("ev") == "register"})
    try:
        out["scheduler"] = json.loads((run / "sched.json").read_text())["pid"]
    except (FileNotFoundError, ValueError, KeyError):
        return out        # the scheduler has not written sched.json yet (or is mid-write)
    return out


def kill_run(p: subprocess.Popen, run: Path | None = None) -> None:
    """SIGKILL a launcher of :func:`start` and every child it recorded for ``run`` that still
    lives. Children run in their own sessions, so killing the launcher's group alone leaves them
    orphaned when a test fails before the launcher has stopped them (a SIGSTOPped agent, say)."""
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)
    for pid in (run_pids(run) if run is not None else {}).values():
        if our_process_alive(pid):
            os.kill(pid, signal.SIGKILL)


def finish(p: subprocess.Popen, timeout_s: float = 120.0, run: Path | None = None) -> subprocess.CompletedProcess:
    """Wait for a process of :func:`start`; on timeout it and the children recorded for ``run``
    are killed."""
    try:
        out, err = p.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        kill_run(p, run)
        out, err = p.communicate()
        raise AssertionError(f"{' '.join(p.args)} timed out\n{out}\n{err}") from None
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def uavrel(args: list[str], timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """Run ``python -m uavrel.cli ARGS`` to the end, bounded."""
    return finish(start(args), timeout_s)


def summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


def events(run: Path) -> list[dict]:
    return read_traces(run)


def state_gap(a: dict, b: dict) -> tuple[float, float]:
    """Largest translation (m) and rotation (rad) difference between two summaries' states."""
    assert set(a["states"]) == set(b["states"])
    dt = dr = 0.0
    for k in a["states"]:
        pa, pb = Pose.from_dict(a["states"][k]), Pose.from_dict(b["states"][k])
        dt = max(dt, float(np.linalg.norm(pa.t - pb.t)))
        dr = max(dr, float(np.radians(geodesic_deg(pa.R, pb.R))))
    return dt, dr


def pid_alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ", 1)[1][0] != "Z"
    except (FileNotFoundError, IndexError):
        return False


def sched_events(run: Path) -> list[dict]:
    """The scheduler's trace records so far (none before it has written any)."""
    p = run / "trace" / "scheduler.jsonl"
    return list(read_trace(p)) if p.exists() else []


def wait_for(pred, timeout_s: float, what: str):
    """Poll ``pred`` until it returns something truthy (returned), or fail the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")
