"""One BLAS thread per process, set before numpy is imported.

Small dense problems (a UAV's local graph) are many times slower with multithreaded BLAS, and a
swarm of 100 processes on 2 cores would oversubscribe them; one thread also keeps results
bit-stable across machines with different core counts (DESIGN.md). Every entry point (the CLI,
the swarm's processes, the tools) calls :func:`pin_blas_threads` first; the launcher passes
:func:`blas_env` to its children.
"""

from __future__ import annotations

import os

BLAS_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def blas_env() -> dict[str, str]:
    """The environment variables that pin BLAS to one thread."""
    return dict.fromkeys(BLAS_VARS, "1")


def pin_blas_threads(force: bool = False) -> None:
    """One BLAS thread for this process (``force``: even where the environment asks otherwise,
    as the benchmarks do so that their figures compare)."""
    for k in BLAS_VARS:
        if force:
            os.environ[k] = "1"
        else:
            os.environ.setdefault(k, "1")
