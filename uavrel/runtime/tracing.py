"""Where an agent's or the scheduler's trace records go: a JSONL file or JSONL text in memory.

Both executors write the same records through the same calls (``write(ev, **fields)``); a swarm
process writes them to its file (:class:`uavrel.trace.TraceWriter`), ``uavrel sim`` keeps them in
a :class:`MemoryTrace` per endpoint and writes the files once at the end. Either way the run
record comes from these records by one function (:func:`uavrel.runtime.record.run_record`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, BinaryIO, Protocol

from uavrel.trace import dumps, loads


class Trace(Protocol):
    def write(self, ev: str, **fields: Any) -> None: ...
    def close(self) -> None: ...


class MemoryTrace:
    """Trace records kept in memory as the JSONL text a trace file would hold, stamped with
    ``clock_ns`` (the in-memory hub's clock).

    Each record is encoded when it is written and decoded when it is read, so readers see what
    they would read from a file (tuples and sets as lists, numpy values as Python ones, a NaN as
    null). Why text and not the dicts: a long run writes millions of records -- every UAV traces
    its control messages and the out-of-range packets it drops in every phase, and DGS at 100 UAVs
    has about ten thousand phases -- and a record as a dict takes about four times the bytes of its
    JSON line; one buffer per endpoint adds no per-record object either."""

    def __init__(self, clock_ns: Callable[[], int]) -> None:
        self.clock_ns = clock_ns
        self._buf = bytearray()
        self.count = 0
        self.last_ev: str | None = None

    def write(self, ev: str, **fields: Any) -> None:
        self._buf += dumps({"ev": ev, "w_ns": self.clock_ns(), **fields})
        self._buf += b"\n"
        self.count += 1
        self.last_ev = ev

    def close(self) -> None:
        """Nothing to release: the records stay in memory for :meth:`read` and :meth:`dump`."""

    def __len__(self) -> int:
        return self.count

    def __iter__(self) -> Iterator[dict]:
        """The records, decoded one at a time (a reader that keeps few of them keeps little)."""
        buf, start = self._buf, 0
        while (end := buf.find(b"\n", start)) >= 0:
            yield loads(bytes(buf[start:end]))
            start = end + 1

    def read(self) -> list[dict]:
        """Every record as a trace file would give it back."""
        return list(self)

    def read_except(self, kinds: frozenset[str]) -> list[dict]:
        """The records but those of ``kinds``, which are not decoded, and the last record whatever
        its kind (the run record takes a UAV's last clock stamp from it; the stamps grow)."""
        heads = tuple(b'{"ev":' + dumps(k) + b"," for k in kinds)
        buf, start, out = self._buf, 0, []
        while (end := buf.find(b"\n", start)) >= 0:
            line = bytes(buf[start:end])
            start = end + 1
            if not line.startswith(heads) or start >= len(buf):
                out.append(loads(line))
        return out

    @property
    def records(self) -> list[dict]:
        """Every record (decoded: for looking at a small run)."""
        return self.read()

    def write_to(self, f: BinaryIO) -> None:
        """The JSONL text, as a trace file holds it."""
        f.write(self._buf)

    def dump(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:
            self.write_to(f)
