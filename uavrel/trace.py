"""JSONL traces: one file per process, one JSON object per line, flushed per line.

Each line is written with a single ``write`` of a complete line on an unbuffered file,
so a process killed with SIGKILL leaves every line it wrote intact (the kernel holds
them) and at most nothing of the line it was writing. Readers skip a torn last line.

Names come from here, and match :mod:`uavrel.rundir` (the reference executor): the
scheduler traces to ``trace/scheduler.jsonl``, UAV 3 to ``trace/uav-003.jsonl`` (its log
goes to ``logs/uav-003.log``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from uavrel.clock import wall_time_ns


def proc_name(who: int | str) -> str:
    """Process name of a UAV id (``uav-003``) or a service (``scheduler``)."""
    return f"uav-{who:03d}" if isinstance(who, int) else str(who)


def trace_path(run_dir: Path, who: int | str) -> Path:
    return Path(run_dir) / "trace" / f"{proc_name(who)}.jsonl"


def log_path(run_dir: Path, who: int | str) -> Path:
    return Path(run_dir) / "logs" / f"{proc_name(who)}.log"


def _default(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, (set, frozenset, tuple)):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


class TraceWriter:
    """Append-only JSONL writer; every record gets ``ev`` and the wall time ``w_ns``."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        self.lines = 0

    def write(self, ev: str, **fields: Any) -> None:
        if self._fd is None:
            return
        rec = {"ev": ev, "w_ns": wall_time_ns(), **fields}
        line = (json.dumps(rec, default=_default, separators=(",", ":")) + "\n").encode()
        os.write(self._fd, line)
        self.lines += 1

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "TraceWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_trace(path: Path) -> Iterator[dict]:
    """Records of one trace file; a torn or garbled line (a kill mid-write) is skipped."""
    with open(path, "rb") as f:
        for raw in f:
            if not raw.endswith(b"\n"):
                return
            try:
                rec = json.loads(raw)
            except ValueError:
                continue
            if isinstance(rec, dict):
                yield rec


def read_run_traces(run_dir: Path) -> dict[str, list[dict]]:
    """All traces of a run directory by process name."""
    out: dict[str, list[dict]] = {}
    for p in sorted((Path(run_dir) / "trace").glob("*.jsonl")):
        out[p.stem] = list(read_trace(p))
    return out
