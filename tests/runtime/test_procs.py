"""The supervisor: stop escalates SIGINT -> SIGTERM -> SIGKILL within its budget, no orphans."""

from __future__ import annotations

import os
import sys
import time

from uavrel.runtime.procs import ProcSpec, Supervisor

STUBBORN = "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); signal.signal(signal.SIGTERM, signal.SIG_IGN); print('up', flush=True); time.sleep(60)"
POLITE = "import time; print('up', flush=True); time.sleep(60)"


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ", 1)[1][0] != "Z"
    except FileNotFoundError:
        return False


def test_stop_all_escalates_and_bounds_time(tmp_path):
    sup = Supervisor()
    a = sup.start(ProcSpec("polite", (sys.executable, "-c", POLITE), log_path=tmp_path / "a.log"))
    b = sup.start(ProcSpec("stubborn", (sys.executable, "-c", STUBBORN), log_path=tmp_path / "b.log"))
    deadline = time.monotonic() + 20
    while b"up" not in (tmp_path / "b.log").read_bytes() or b"up" not in (tmp_path / "a.log").read_bytes():
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert os.getpgid(a.pid) == a.pid          # own process group
    t0 = time.monotonic()
    rcs = sup.stop_all(total_s=2.0)
    assert time.monotonic() - t0 < 2.5
    assert rcs["polite"] != 0 and rcs["stubborn"] == -9
    assert not _alive(a.pid) and not _alive(b.pid)
    assert sup.stop_all() == rcs                # idempotent


def test_failed_lists_nonzero_exits(tmp_path):
    with Supervisor() as sup:
        c = sup.start(ProcSpec("bad", (sys.executable, "-c", "raise SystemExit(3)")))
        assert sup.wait([c], 10)
        assert [x.spec.name for x in sup.failed()] == ["bad"]
