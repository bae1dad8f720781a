"""Shared helpers of the real-process swarm tests: run the CLI in a subprocess, bounded."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

from uavrel.lie import Pose, geodesic_deg
from uavrel.rundir import read_traces

ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
QUICKSTART = Path(__file__).resolve().parents[1] / "scenarios" / "quickstart.yaml"


def start(args: list[str]) -> subprocess.Popen:
    """Start ``python -m uavrel.cli ARGS`` in its own process group."""
    return subprocess.Popen([sys.executable, "-m", "uavrel.cli", *args], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def finish(p: subprocess.Popen, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """Wait for a process of :func:`start`; its group is killed on timeout."""
    try:
        out, err = p.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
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
