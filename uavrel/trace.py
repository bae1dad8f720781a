"""JSONL traces: one file per process, one JSON object per line, flushed per line.

Each line is written whole or not at all: ``write`` calls on an ``O_APPEND`` descriptor
until the complete line is in (a short write is continued), and a write that fails part
way (ENOSPC, EIO) cuts the file back to the end of the previous line and raises
:class:`TraceError` (one line for the user); the writer then drops further records. A
process killed with SIGKILL leaves every line it wrote intact (the kernel holds them).
Readers skip a torn or garbled line all the same.

Records are encoded with orjson (:func:`dumps`, :func:`loads`): a swarm writes one line per
packet per process and ``uavrel sim`` writes every run's records at once, and the standard
library's encoder made that a large share of a run. Its one difference from ``json``: a NaN or
infinite float is written as ``null``.

The files' names come from :mod:`uavrel.names`: the scheduler traces to
``trace/scheduler.jsonl``, UAV 3 to ``trace/uav-003.jsonl``.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import orjson

from uavrel.clock import wall_time_ns


def _default(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, (set, frozenset, tuple)):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def dumps(rec: dict) -> bytes:
    """``rec`` as one line of JSON, without the newline (tuples and sets as lists, numpy values as
    Python ones). An integer beyond 64 bits, which orjson refuses, goes through ``json``."""
    try:
        return orjson.dumps(rec, default=_default, option=_OPTIONS)
    except orjson.JSONEncodeError:
        return json.dumps(rec, default=_default, separators=(",", ":")).encode()


def loads(raw: bytes | str) -> Any:
    """One JSON document (``ValueError`` if it is not one)."""
    return orjson.loads(raw)


class TraceError(OSError):
    """A trace line could not be written (no space left, I/O error): one line for the user."""


def write_all(fd: int, data: bytes) -> None:
    """Write all of ``data`` to ``fd``, continuing after short writes (OSError if it cannot)."""
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        if n <= 0:
            raise OSError(errno.EIO, "write returned 0 bytes")
        view = view[n:]


def atomic_write_text(path: Path, text: str) -> None:
    """``path`` gets ``text`` whole or keeps what it had: a temporary file beside it, fsynced, then
    renamed over it (a full disk leaves no 0-byte file; the temporary one is removed)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            write_all(fd, text.encode())
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):      # the temporary file may never have been created
            os.unlink(tmp)
        raise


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
        line = dumps(rec) + b"\n"
        try:
            n = os.write(self._fd, line)
            if n != len(line):          # short write: the rest, or cut the torn line back out
                start = os.lseek(self._fd, 0, os.SEEK_END) - max(n, 0)
                try:
                    write_all(self._fd, line[max(n, 0):])
                except OSError:
                    os.ftruncate(self._fd, max(start, 0))
                    raise
        except OSError as exc:
            fd, self._fd = self._fd, None       # no further records: the next might fit and mislead
            with contextlib.suppress(OSError):  # the write error is the one to report
                os.close(fd)
            raise TraceError(exc.errno, f"cannot write {self.path}: {exc.strerror or exc}") from None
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
                rec = loads(raw)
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
