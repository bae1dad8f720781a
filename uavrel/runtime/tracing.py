"""Where an agent's or the scheduler's trace records go: a JSONL file or a list in memory.

Both executors write the same records through the same calls (``write(ev, **fields)``); a swarm
process writes them to its file (:class:`uavrel.trace.TraceWriter`), ``uavrel sim`` keeps them in
a :class:`MemoryTrace` per endpoint and writes the files once at the end. Either way the run
record comes from these records by one function (:func:`uavrel.runtime.record.run_record`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from uavrel.trace import dumps, loads


#: Records whose fields are all scalars (str, int, float, bool, None): JSON leaves them unchanged.
SCALAR_EVENTS = frozenset(("sent", "recv", "drop", "ctrl", "collision", "duplicate"))


class Trace(Protocol):
    def write(self, ev: str, **fields: Any) -> None: ...
    def close(self) -> None: ...


class MemoryTrace:
    """Trace records kept in a list, stamped with ``clock_ns`` (the in-memory hub's clock).

    A record is normalised as JSON would leave it (tuples and sets as lists, numpy values as
    Python ones) when it is read back, so readers see what they would read from a file."""

    def __init__(self, clock_ns: Callable[[], int]) -> None:
        self.clock_ns = clock_ns
        self.records: list[dict] = []

    def write(self, ev: str, **fields: Any) -> None:
        self.records.append({"ev": ev, "w_ns": self.clock_ns(), **fields})

    def close(self) -> None:
        """Nothing to release: the records stay in memory for :meth:`read` and :meth:`dump`."""

    def read(self) -> list[dict]:
        """The records as a trace file would give them back (the per-packet records hold only
        scalars, which JSON gives back as they are, so only the others are passed through it)."""
        return [r if r["ev"] in SCALAR_EVENTS else loads(dumps(r)) for r in self.records]

    def dump(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:
            f.writelines(dumps(r) + b"\n" for r in self.records)
