"""Disk faults and the run directory: whole trace lines, atomic files, an atomic claim, free space,
ENOSPC during a run (docs/RUNTIME.md "Faults")."""

from __future__ import annotations

import errno
import json
import multiprocessing as mp
import os
import subprocess
import time

import pytest

from swarm_helpers import QUICKSTART, finish, kill_run, start, uavrel

import uavrel.rundir as rundir
import uavrel.trace as trace_mod
from uavrel.trace import TraceWriter, read_trace


def _lines(p):
    return p.read_bytes().split(b"\n")


def test_short_write_is_continued(tmp_path, monkeypatch):
    """A short os.write used to be ignored: the rest of the line was lost (torn line)."""
    real = os.write

    def short(fd, data):
        return real(fd, bytes(data[: max(1, len(data) // 3)]))

    p = tmp_path / "t.jsonl"
    w = TraceWriter(p)
    monkeypatch.setattr(trace_mod.os, "write", short)
    for k in range(5):
        w.write("x", k=k, pad="y" * 50)
    w.close()
    recs = list(read_trace(p))
    assert [r["k"] for r in recs] == list(range(5))
    assert p.read_bytes().endswith(b"\n") and all(json.loads(x) for x in _lines(p) if x)


def test_failed_write_leaves_no_torn_line(tmp_path, monkeypatch):
    """ENOSPC part way through a line: the file is cut back to the last whole line, one TraceError,
    later records are dropped (no traceback storm, no torn line)."""
    real = os.write
    calls = {"n": 0}

    def full_after_half(fd, data):
        calls["n"] += 1
        if calls["n"] == 1:
            return real(fd, bytes(data[: len(data) // 2]))
        raise OSError(errno.ENOSPC, "No space left on device")

    p = tmp_path / "t.jsonl"
    w = TraceWriter(p)
    w.write("ok", k=0)
    monkeypatch.setattr(trace_mod.os, "write", full_after_half)
    with pytest.raises(trace_mod.TraceError) as ei:
        w.write("torn", k=1, pad="z" * 80)
    assert ei.value.errno == errno.ENOSPC and "\n" not in str(ei.value)
    monkeypatch.setattr(trace_mod.os, "write", real)
    w.write("after", k=2)          # dropped: the writer is closed after a failure
    w.close()
    assert p.read_bytes().endswith(b"\n")
    assert [r["ev"] for r in read_trace(p)] == ["ok"]


def test_reader_skips_a_torn_last_line(tmp_path):
    p = tmp_path / "t.jsonl"
    p.write_bytes(b'{"ev":"a"}\n{"ev":"b"}\n{"ev":"c","x":[1,2')
    assert [r["ev"] for r in read_trace(p)] == ["a", "b"]


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    p = tmp_path / "processes.json"
    trace_mod.atomic_write_text(p, '{"a": 1}')

    def enospc(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(trace_mod.os, "write", enospc)
    with pytest.raises(OSError):
        trace_mod.atomic_write_text(p, '{"a": 2}')
    assert json.loads(p.read_text()) == {"a": 1}
    assert [x.name for x in tmp_path.iterdir()] == ["processes.json"]      # no temporary left


def _claim(path, barrier, q):
    barrier.wait()
    try:
        rundir.claim_run_dir(path)
        q.put("won")
    except Exception as exc:
        q.put(f"lost: {exc}")


def test_run_dir_claim_is_atomic(tmp_path):
    """Eight processes claim one folder at the same moment: exactly one takes it."""
    ctx = mp.get_context("fork")
    for k in range(5):
        path = tmp_path / f"run{k}"
        barrier, q = ctx.Barrier(8), ctx.Queue()
        ps = [ctx.Process(target=_claim, args=(path, barrier, q)) for _ in range(8)]
        for p in ps:
            p.start()
        for p in ps:
            p.join(30)
        out = [q.get(timeout=5) for _ in ps]
        assert out.count("won") == 1, out
        assert all(o == "won" or o.startswith("lost: --out") for o in out)


def test_two_launchers_on_one_out(tmp_path):
    """Two `swarm up --out SAME` at the same moment: one exits 2 with one line, one runs."""
    run = tmp_path / "run"
    args = ["swarm", "up", str(QUICKSTART), "--out", str(run), "-q", "--set", "n_uavs=3"]
    a, b = start(args), start(args)
    try:
        loser = None
        deadline = time.monotonic() + 60
        while loser is None and time.monotonic() < deadline:
            loser = next((p for p in (a, b) if p.poll() is not None), None)
            time.sleep(0.05)
        assert loser is not None
        out, err = loser.communicate(timeout=10)
        assert loser.returncode == 2, out + err
        assert err.strip().count("\n") == 0 and err.startswith("error: --out") and "Traceback" not in err
        winner = b if loser is a else a
        res = finish(winner, 120, run)
        assert res.returncode == 0, res.stdout + res.stderr
    finally:
        kill_run(a, run)
        kill_run(b, run)


def test_free_space_estimate(tmp_path, monkeypatch):
    import shutil

    rundir.check_free_space(tmp_path, 10)                # this disk has room
    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10**9, 10**9 - 10**6, 10**6))
    with pytest.raises(rundir.RunDirError, match="MB free"):
        rundir.check_free_space(tmp_path, 10)


@pytest.fixture
def small_fs(tmp_path):
    """A tmpfs of 40 MB the test mounts and removes (we are root in the test sandbox)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=40m", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_too_little_free_space_is_one_line_exit_3(small_fs):
    ballast = small_fs / "ballast"
    with open(ballast, "wb") as f:
        f.write(b"\0" * (36 * 2**20))
    res = uavrel(["swarm", "up", str(QUICKSTART), "--out", str(small_fs / "run"), "-q"], 60)
    assert res.returncode == 3, res.stdout + res.stderr
    assert "MB free" in res.stderr and "Traceback" not in res.stderr + res.stdout
    assert not (small_fs / "run" / "trace").exists()             # nothing started


def test_disk_full_during_a_run(small_fs):
    """The disk fills once the run has started: every process ends with one line (no traceback),
    the launcher exits 3 and leaves no 0-byte processes.json, and no trace has a torn line."""
    run = small_fs / "run"
    launcher = start(["swarm", "up", str(QUICKSTART), "--out", str(run), "-q", "--set", "n_uavs=4"])
    try:
        deadline = time.monotonic() + 60
        while not (run / "sched.json").exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert (run / "sched.json").exists()
        with open(small_fs / "ballast", "wb") as f:      # fill it to the last byte
            try:
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            except OSError as exc:
                assert exc.errno == errno.ENOSPC
        res = finish(launcher, 120, run)
    finally:
        kill_run(launcher, run)
    assert res.returncode == 3, res.stdout + res.stderr
    assert "Traceback" not in res.stdout + res.stderr
    assert len(res.stderr.strip().splitlines()) <= 2, res.stderr
    p = run / "processes.json"
    if p.exists():
        assert json.loads(p.read_text())["returncodes"]
    for t in (run / "trace").glob("*.jsonl"):
        data = t.read_bytes()
        assert not data or data.endswith(b"\n"), t
        assert all(json.loads(x) for x in data.split(b"\n") if x)
