"""The only module that reads the host's clocks.

CPU time of a node step is what the virtual clock charges for computation under
``time.compute: measured`` (DESIGN.md, "Time"; the default modelled clock is
uavrel/workmeter.py); wall time is traced beside it. Injected as functions so tests can fake them.
"""

from __future__ import annotations

import time
from collections.abc import Callable

CpuClock = Callable[[], float]


def cpu_time_s() -> float:
    """CPU time of the calling thread (seconds)."""
    return time.thread_time()


def wall_time_s() -> float:
    """Monotonic wall time (seconds)."""
    return time.monotonic()


def wall_time_ns() -> int:
    """Wall-clock time since the epoch (nanoseconds), for traces comparable across processes."""
    return time.time_ns()


def sleep_s(seconds: float) -> None:
    """Sleep (used only by process plumbing, never as a readiness check)."""
    time.sleep(seconds)
