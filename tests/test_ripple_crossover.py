"""Smoke test: tools/ripple_crossover.py runs end to end on quickstart and prints its figures.

The tool asserts that re-timing RIPPLE's phases on the scenario's own radio gives back the
run's own iteration time, so this also checks schedule.retime_ms on a whole multi-scheme run.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ripple_crossover_runs_and_prints_the_plane():
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "ripple_crossover.py"),
                          str(ROOT / "scenarios" / "quickstart.yaml"), "--seeds", "1"],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("seed 1: PBM rounds parallel")
    rows = [x for x in lines if re.match(r"\s+\d+\.\d+\s+\|", x)]          # one per compute speed
    assert len(rows) == 4 and sum(x.count("*") for x in rows) == 1      # the scenario's own cell, once
    assert any("time criteria hold" in x for x in lines)
