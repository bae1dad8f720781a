"""The in-memory and the spooled traces keep their records as the JSONL text a trace file would
hold, and give them back as a file would; the spooled one keeps only a bounded tail in memory."""

from __future__ import annotations

import io
import os

import numpy as np
import pytest

from uavrel.runtime.tracing import FLUSH_BYTES, JsonlSpool, MemoryTrace, SpoolDir, SpooledTrace
from uavrel.trace import read_trace


@pytest.fixture(params=["memory", "spooled"])
def make_trace(request, tmp_path):
    """A factory of traces of either kind, clocked by ``clock``."""
    def make(clock):
        if request.param == "memory":
            return MemoryTrace(clock)
        return SpooledTrace(clock, tmp_path / "spool" / "t.jsonl")
    return make


def test_records_come_back_as_a_file_gives_them(tmp_path, make_trace):
    clock = iter(range(10, 100))
    tr = make_trace(lambda: next(clock))
    tr.write("ctrl", dir="rx", op="phase", bytes=53, phase=1)
    tr.write("state", uav=3, t=np.array([1.0, 2.0, 3.0]), q=(1.0, 0.0, 0.0, 0.0), cost=float("nan"))
    tr.write("final", uav=3, drops={"range": 2}, guesses={4})
    assert len(tr) == 3 and tr.last_ev == "final"
    recs = tr.read()
    assert recs[0] == {"ev": "ctrl", "w_ns": 10, "dir": "rx", "op": "phase", "bytes": 53, "phase": 1}
    assert recs[1]["t"] == [1.0, 2.0, 3.0] and recs[1]["q"] == [1.0, 0.0, 0.0, 0.0] and recs[1]["cost"] is None
    assert recs[2]["guesses"] == [4]
    assert list(tr) == recs == tr.records
    tr.dump(tmp_path / "out" / "t.jsonl")
    assert list(read_trace(tmp_path / "out" / "t.jsonl")) == recs
    buf = io.BytesIO()
    tr.write_to(buf)
    assert buf.getvalue() == (tmp_path / "out" / "t.jsonl").read_bytes()
    assert buf.getvalue().count(b"\n") == 3


def test_an_empty_trace_reads_empty(make_trace):
    tr = make_trace(lambda: 0)
    assert len(tr) == 0 and tr.read() == [] and tr.last_ev is None


def test_read_except_skips_the_kinds_but_keeps_the_last_record(make_trace):
    tr = make_trace(iter(range(100)).__next__)
    tr.write("ctrl", dir="rx", op="phase", bytes=1)
    tr.write("sent", uav=1, type="x", seq=1, phase=1, slot=0, bytes=9, tv_ms=0.0)
    tr.write("ctrl", dir="tx", op="report", bytes=2)
    assert [r["ev"] for r in tr.read_except(frozenset({"ctrl"}))] == ["sent", "ctrl"]
    tr.write("final", uav=1)
    assert [r["ev"] for r in tr.read_except(frozenset({"ctrl"}))] == ["sent", "final"]
    assert [r["ev"] for r in tr.read_except(frozenset())] == ["ctrl", "sent", "ctrl", "final"]


def test_a_spooled_trace_streams_its_records_to_its_file(tmp_path):
    """Written record by record, the file grows and what is held in memory stays under
    FLUSH_BYTES (plus one line); the file ends byte for byte as the in-memory text."""
    spooled = SpooledTrace(iter(range(10**6)).__next__, tmp_path / "s.jsonl")
    mem = MemoryTrace(iter(range(10**6)).__next__)
    sizes = []
    for k in range(20_000):
        fields = {"uav": k % 7, "phase": k // 10, "dir": "rx", "op": "phase", "bytes": 53 + k % 11}
        spooled.write("ctrl", **fields)
        mem.write("ctrl", **fields)
        assert len(spooled._pending) < FLUSH_BYTES + 200
        if k % 1000 == 999:
            sizes.append((tmp_path / "s.jsonl").stat().st_size)
    assert sizes == sorted(sizes) and sizes[0] > 0 and len(set(sizes)) > 10
    assert len(spooled) == len(mem) == 20_000
    spooled.close()
    buf = io.BytesIO()
    mem.write_to(buf)
    assert (tmp_path / "s.jsonl").read_bytes() == buf.getvalue()


def test_an_event_spool_gives_its_records_back_each_time_it_is_iterated(tmp_path):
    ev = JsonlSpool(tmp_path / "e.jsonl")
    recs = [{"ev": "sent", "uav": k, "bytes": 10 * k} for k in range(5000)]
    ev.extend(recs[:10])
    for r in recs[10:]:
        ev.append(r)
    assert list(ev) == recs and list(ev) == recs and len(ev) == 5000


def test_a_spool_folder_goes_when_nothing_refers_to_it():
    import gc

    spool = SpoolDir()
    path = spool.path
    tr = SpooledTrace(lambda: 0, path / "trace" / "x.jsonl", spool)
    tr.write("start", uav=1)
    tr.close()
    del spool
    gc.collect()
    assert path.exists()            # the trace keeps its folder
    del tr
    gc.collect()
    assert not path.exists()


def test_spool_folders_of_exited_processes_are_removed_and_live_ones_kept(tmp_path):
    import subprocess
    import sys

    from uavrel.runtime.tracing import remove_orphan_spools

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()                                     # its PID now names no process
    dead = tmp_path / f"uavrel-sim-{child.pid}-abc"
    live = tmp_path / f"uavrel-sim-{os.getppid()}-def"
    other = tmp_path / "uavrel-sim-notapid"
    for d in (dead, live, other):
        (d / "trace").mkdir(parents=True)
        (d / "trace" / "x.jsonl").write_bytes(b"{}\n")
    assert remove_orphan_spools(root=tmp_path) == [dead]
    assert not dead.exists() and live.exists() and other.exists()


def test_a_spool_folder_is_named_by_its_process():
    spool = SpoolDir()
    assert spool.path.name.startswith(f"uavrel-sim-{os.getpid()}-")
    spool.cleanup()
    assert not spool.path.exists()
