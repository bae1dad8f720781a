"""Where the tests find the g2o pose-graph benchmarks (tests/data/g2o/README.md)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

IN_REPO = Path(__file__).resolve().parent / "data" / "g2o"
#: The large benchmarks, used by slow tests only, are outside the repository.
OUTSIDE = Path(os.environ.get("UAVREL_G2O_DIR", "/work/shared/data/g2o"))


def g2o_path(name: str) -> Path:
    """The benchmark file ``name``: in the repository (the small ones CI uses), else in
    :data:`OUTSIDE`; the test is skipped, naming the file, when neither has it."""
    for d in (IN_REPO, OUTSIDE):
        if (d / name).exists():
            return d / name
    pytest.skip(f"benchmark file {name} not in {IN_REPO} or {OUTSIDE} (set UAVREL_G2O_DIR)")
