"""Smoke test: tools/bench_solver.py runs end to end and prints its figures (no timing asserted)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_solver_runs_and_prints_figures():
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_solver.py"), "--sizes", "8", "--repeat", "1"],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    for key in ("centralized dense", "centralized sparse", "local nbm", "local pbm", "cpu median"):
        assert key in out.stdout


def test_bench_solver_bad_scenario_is_one_line_error():
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_solver.py"), "--scenario", "/no/such.yaml"],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 2
    assert out.stderr.strip().startswith("error:") and "Traceback" not in out.stderr
