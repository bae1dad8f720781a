"""Where an agent's or the scheduler's trace records go: a JSONL file, as it is written.

Both executors write the same records through the same calls (``write(ev, **fields)``); a swarm
process writes them to its file (:class:`uavrel.trace.TraceWriter`), ``uavrel sim`` to a
:class:`SpooledTrace` per endpoint: the same JSONL lines, appended to a file in a spool folder
(:class:`SpoolDir`) whenever a few tens of kilobytes have gathered. Either way the run record
comes from these records by one function (:func:`uavrel.runtime.record.run_record`), reading one
record at a time, and the run directory's trace files are these files.

Why files and not memory: a long run writes millions of records -- every UAV traces its control
messages and the out-of-range packets it drops in every phase, and DGS at 100 UAVs has about ten
thousand phases (11 M records, 1.2 GB of JSONL) -- so anything kept per record grows with the
run's length; a spooled trace keeps at most :data:`FLUSH_BYTES` of it in memory.

:class:`MemoryTrace` keeps the JSONL text in memory instead (for a short run read in a test, or
a replay of a trace file's records).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import weakref
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, BinaryIO, Protocol

from uavrel.trace import TraceError, dumps, loads

#: Bytes of JSONL a spooled file gathers in memory before they are appended to its file: large
#: enough that a write(2) per flush costs nothing beside encoding, small enough that a 500-UAV
#: swarm's 501 traces hold 32 MB at most.
FLUSH_BYTES = 1 << 16


class Trace(Protocol):
    def write(self, ev: str, **fields: Any) -> None: ...
    def close(self) -> None: ...


def _heads(kinds: frozenset[str]) -> tuple[bytes, ...]:
    """The first bytes of a JSONL line of each kind (every record starts with its ``ev``)."""
    return tuple(b'{"ev":' + dumps(k) + b"," for k in kinds)


def _skip_kinds(lines: Iterator[bytes], kinds: frozenset[str]) -> Iterator[dict]:
    """The records of ``lines`` but those of ``kinds``, which are not decoded, and the last record
    whatever its kind (the run record takes a UAV's last clock stamp from it; the stamps grow)."""
    heads = _heads(kinds)
    prev: bytes | None = None
    for line in lines:
        if prev is not None and not prev.startswith(heads):
            yield loads(prev)
        prev = line
    if prev is not None:
        yield loads(prev)


class _JsonlRecords(ABC):
    """The readers of a JSONL text that ``lines()`` gives line by line (a spool file or a buffer):
    records decoded one at a time, as a trace file's reader gets them."""

    @abstractmethod
    def lines(self) -> Iterator[bytes]:
        """The JSONL lines, ``\n``-terminated, one at a time (each subclass holds them its own way)."""

    def __iter__(self) -> Iterator[dict]:
        """The records, decoded one at a time (a reader that keeps few of them keeps little)."""
        for line in self.lines():
            yield loads(line)

    def read(self) -> list[dict]:
        """Every record as a trace file would give it back."""
        return list(self)

    def iter_except(self, kinds: frozenset[str]) -> Iterator[dict]:
        """The records but those of ``kinds``, which are not decoded, and the last record whatever
        its kind (the run record takes a UAV's last clock stamp from it; the stamps grow)."""
        return _skip_kinds(self.lines(), kinds)

    def read_except(self, kinds: frozenset[str]) -> list[dict]:
        return list(self.iter_except(kinds))

    @property
    def records(self) -> list[dict]:
        """Every record (decoded: for looking at a small run)."""
        return self.read()


def _running(pid: int) -> bool:
    """Whether a process with this PID exists (one of another user's counts as running)."""
    try:
        os.kill(pid, 0)      # signal 0: only the existence check
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, but is not ours to signal
        return True
    return True


def remove_orphan_spools(prefix: str = "uavrel-sim-", root: Path | None = None) -> list[Path]:
    """Remove spool folders ``<root>/<prefix><pid>-*`` of this user whose creator has exited;
    returns those removed. A folder of a live process, of another user, or not named by a
    PID is left alone (a PID reused since counts as live: the folder then waits for the next sweep)."""
    root = Path(root or tempfile.gettempdir())
    removed = []
    for d in root.glob(f"{prefix}*"):
        pid = d.name[len(prefix):].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            if not d.is_dir() or d.is_symlink() or d.stat().st_uid != os.getuid():
                continue
        except OSError:   # gone meanwhile (another sweep, or its owner's cleanup)
            continue
        if not _running(int(pid)):
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
    return removed


class SpoolDir:
    """A temporary folder for a run's spooled files, removed when nothing refers to it any more
    (every :class:`JsonlSpool` in it keeps it alive) or when the interpreter exits.

    The folder's name carries the creating process's PID (``uavrel-sim-<pid>-...``). A process
    killed outright (SIGKILL, out of memory) cannot remove its folder, so each new one first
    removes the folders, of this user, whose creator is no longer running."""

    def __init__(self, prefix: str = "uavrel-sim-") -> None:
        remove_orphan_spools(prefix)
        self.path = Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-"))
        self._remove = weakref.finalize(self, shutil.rmtree, self.path, ignore_errors=True)

    def cleanup(self) -> None:
        """Remove the folder now (its spools cannot be read afterwards)."""
        self._remove()


class JsonlSpool(_JsonlRecords):
    """JSON records appended to a JSONL file, at most :data:`FLUSH_BYTES` of them held in memory;
    iterated, it decodes the file one record at a time (each iteration reads it again).

    The file is opened for each flush and closed again, so thousands of spools hold no file
    descriptor. ``spool`` is the folder the file lives in (kept alive by the spool); a spool made
    with ``temporary=True`` also removes its own file when it is collected."""

    def __init__(self, path: Path, spool: SpoolDir | None = None, temporary: bool = False) -> None:
        self.path = Path(path)
        self.spool = spool
        self._pending = bytearray()
        self.count = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_bytes(b"")
        if temporary:
            weakref.finalize(self, _unlink, self.path)

    def append(self, rec: dict) -> None:
        self.append_line(dumps(rec) + b"\n")

    def extend(self, recs) -> None:
        for r in recs:
            self.append(r)

    def append_line(self, line: bytes) -> None:
        """One JSONL line (``\\n``-terminated), as it is."""
        self._pending += line
        self.count += 1
        if len(self._pending) >= FLUSH_BYTES:
            self.flush()

    def flush(self) -> None:
        """Append the gathered lines to the file (:class:`~uavrel.trace.TraceError` if it cannot:
        a full disk ends the run with one line, as it ends a swarm process)."""
        if not self._pending:
            return
        try:
            with open(self.path, "ab") as f:
                f.write(self._pending)
        except OSError as exc:
            raise TraceError(exc.errno, f"cannot write {self.path}: {exc.strerror or exc}") from None
        self._pending.clear()

    def close(self) -> None:
        """Flush: the file holds every record (more may still be appended)."""
        self.flush()

    def __len__(self) -> int:
        return self.count

    def lines(self) -> Iterator[bytes]:
        """The JSONL lines written so far, one at a time."""
        self.flush()
        with open(self.path, "rb") as f:
            yield from f

    def write_to(self, f: BinaryIO) -> None:
        """The JSONL text, as a trace file holds it (copied in blocks)."""
        self.flush()
        with open(self.path, "rb") as src:
            shutil.copyfileobj(src, f)

    def dump(self, path: Path) -> None:
        """The file at ``path`` too: a hard link where the file system allows one, else a copy."""
        self.flush()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists() and path.samefile(self.path):
            return
        try:
            os.link(self.path, path)
        except OSError:     # another file system (or no hard links there): the bytes are copied
            shutil.copyfile(self.path, path)


def _unlink(path: Path) -> None:
    with contextlib.suppress(OSError):      # already gone with its spool folder: nothing to remove
        os.unlink(path)


class SpooledTrace(JsonlSpool):
    """One endpoint's trace records, stamped with ``clock_ns`` (the in-memory hub's clock) and
    spooled to ``path`` as their JSONL lines.

    Readers see what they would read from a trace file (tuples and sets as lists, numpy values as
    Python ones, a NaN as null), because that is what they read."""

    def __init__(self, clock_ns: Callable[[], int], path: Path, spool: SpoolDir | None = None) -> None:
        super().__init__(path, spool)
        self.clock_ns = clock_ns
        self.last_ev: str | None = None

    def write(self, ev: str, **fields: Any) -> None:
        self.append_line(dumps({"ev": ev, "w_ns": self.clock_ns(), **fields}) + b"\n")
        self.last_ev = ev


class MemoryTrace(_JsonlRecords):
    """Trace records kept in memory as the JSONL text a trace file would hold, stamped with
    ``clock_ns``: for short runs and replays (``uavrel sim`` spools its traces to files:
    :class:`SpooledTrace`).

    Each record is encoded when it is written and decoded when it is read, so readers see what
    they would read from a file. Text and not the dicts: a record as a dict takes about four times
    the bytes of its JSON line, and one buffer adds no per-record object."""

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

    def lines(self) -> Iterator[bytes]:
        buf, start = self._buf, 0
        while (end := buf.find(b"\n", start)) >= 0:
            yield bytes(buf[start:end + 1])
            start = end + 1

    def write_to(self, f: BinaryIO) -> None:
        """The JSONL text, as a trace file holds it."""
        f.write(self._buf)

    def dump(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:
            self.write_to(f)
