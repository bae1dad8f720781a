"""MemoryTrace keeps its records as the JSONL text a trace file would hold, and gives them back as
a file would."""

from __future__ import annotations

import io

import numpy as np

from uavrel.runtime.tracing import MemoryTrace
from uavrel.trace import read_trace


def test_records_come_back_as_a_file_gives_them(tmp_path):
    clock = iter(range(10, 100))
    tr = MemoryTrace(lambda: next(clock))
    tr.write("ctrl", dir="rx", op="phase", bytes=53, phase=1)
    tr.write("state", uav=3, t=np.array([1.0, 2.0, 3.0]), q=(1.0, 0.0, 0.0, 0.0), cost=float("nan"))
    tr.write("final", uav=3, drops={"range": 2}, guesses={4})
    assert len(tr) == 3 and tr.last_ev == "final"
    recs = tr.read()
    assert recs[0] == {"ev": "ctrl", "w_ns": 10, "dir": "rx", "op": "phase", "bytes": 53, "phase": 1}
    assert recs[1]["t"] == [1.0, 2.0, 3.0] and recs[1]["q"] == [1.0, 0.0, 0.0, 0.0] and recs[1]["cost"] is None
    assert recs[2]["guesses"] == [4]
    assert list(tr) == recs == tr.records
    tr.dump(tmp_path / "t.jsonl")
    assert list(read_trace(tmp_path / "t.jsonl")) == recs
    buf = io.BytesIO()
    tr.write_to(buf)
    assert buf.getvalue() == (tmp_path / "t.jsonl").read_bytes()
    assert buf.getvalue().count(b"\n") == 3


def test_an_empty_trace_reads_empty():
    tr = MemoryTrace(lambda: 0)
    assert len(tr) == 0 and tr.read() == [] and tr.last_ev is None


def test_read_except_skips_the_kinds_but_keeps_the_last_record():
    tr = MemoryTrace(iter(range(100)).__next__)
    tr.write("ctrl", dir="rx", op="phase", bytes=1)
    tr.write("sent", uav=1, type="x", seq=1, phase=1, slot=0, bytes=9, tv_ms=0.0)
    tr.write("ctrl", dir="tx", op="report", bytes=2)
    assert [r["ev"] for r in tr.read_except(frozenset({"ctrl"}))] == ["sent", "ctrl"]
    tr.write("final", uav=1)
    assert [r["ev"] for r in tr.read_except(frozenset({"ctrl"}))] == ["sent", "final"]
    assert [r["ev"] for r in tr.read_except(frozenset())] == ["ctrl", "sent", "ctrl", "final"]
