"""The supervisor: stop escalates SIGINT -> SIGTERM -> SIGKILL within its budget, no orphans."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from swarm_helpers import pid_alive

from uavrel.runtime import procs
from uavrel.runtime.procs import ProcSpec, Supervisor

STUBBORN = "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); signal.signal(signal.SIGTERM, signal.SIG_IGN); print('up', flush=True); time.sleep(60)"
POLITE = "import time; print('up', flush=True); time.sleep(60)"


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
    assert not pid_alive(a.pid) and not pid_alive(b.pid)
    assert sup.stop_all() == rcs                # idempotent


def test_failed_lists_nonzero_exits(tmp_path):
    with Supervisor() as sup:
        c = sup.start(ProcSpec("bad", (sys.executable, "-c", "raise SystemExit(3)")))
        assert sup.wait([c], 10)
        assert [x.spec.name for x in sup.failed()] == ["bad"]


# ----------------------------------------------------------------- forked children (the zygote path)

ROOT = Path(__file__).resolve().parents[2]


def in_fresh_pytest(request) -> bool:
    """A process that holds a Zenoh session must not fork (the supervisor refuses), and an earlier
    test of this pytest process may have opened one (tests/net): the test then runs alone in a fresh
    pytest (True: it did, and passed there)."""
    if not procs.zenoh_session_open():
        return False
    r = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", request.node.nodeid],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "1 passed" in r.stdout, r.stdout + r.stderr
    return True



def _stubborn() -> int:
    import signal as sig
    sig.signal(sig.SIGINT, sig.SIG_IGN)
    sig.signal(sig.SIGTERM, sig.SIG_IGN)
    print("up", flush=True)
    time.sleep(60)
    return 0


def _polite() -> int:
    print("up", os.environ.get("UAVREL_TEST_FORK"), os.getsid(0), os.getpgid(0), flush=True)
    time.sleep(60)
    return 0


def test_a_forked_child_is_supervised_as_an_execd_one(tmp_path, request):
    if in_fresh_pytest(request):
        return
    sup = Supervisor()
    a = sup.start(ProcSpec("polite", ("-",), {"UAVREL_TEST_FORK": "yes"}, log_path=tmp_path / "a.log"),
                  fork=_polite)
    b = sup.start(ProcSpec("stubborn", ("-",), log_path=tmp_path / "b.log"), fork=_stubborn)
    deadline = time.monotonic() + 20
    while b"up" not in (tmp_path / "b.log").read_bytes() or b"up" not in (tmp_path / "a.log").read_bytes():
        assert time.monotonic() < deadline
        time.sleep(0.02)
    # its own session and process group, the spec's environment, its output in its log
    assert (tmp_path / "a.log").read_text().split() == ["up", "yes", str(a.pid), str(a.pid)]
    assert os.getpgid(a.pid) == a.pid and os.getsid(a.pid) == a.pid
    assert "UAVREL_TEST_FORK" not in os.environ            # set in the child only
    assert open(f"/proc/{a.pid}/comm").read().strip() == "polite"
    t0 = time.monotonic()
    rcs = sup.stop_all(total_s=2.0)
    assert time.monotonic() - t0 < 2.5
    assert rcs["polite"] == -2 and rcs["stubborn"] == -9    # SIGINT's default; SIGKILL for the stubborn one
    assert not pid_alive(a.pid) and not pid_alive(b.pid)


def test_a_forked_childs_return_value_exception_and_exit_are_its_exit_code(tmp_path, request):
    if in_fresh_pytest(request):
        return
    def boom() -> int:
        raise ValueError("a bug in the child")

    with Supervisor() as sup:
        ok = sup.start(ProcSpec("ok", ("-",)), fork=lambda: 0)
        three = sup.start(ProcSpec("three", ("-",)), fork=lambda: 3)
        exits = sup.start(ProcSpec("exits", ("-",)), fork=lambda: sys.exit(5))
        bad = sup.start(ProcSpec("bad", ("-",), log_path=tmp_path / "bad.log"), fork=boom)
        assert sup.wait([ok, three, exits, bad], 20)
        assert [c.poll() for c in (ok, three, exits, bad)] == [0, 3, 5, procs.FORK_UNCAUGHT]
        assert "ValueError: a bug in the child" in (tmp_path / "bad.log").read_text()
        assert sorted(x.spec.name for x in sup.failed()) == ["bad", "exits", "three"]


def test_no_fork_after_a_zenoh_session_was_opened(tmp_path):
    """ZENOH.md section 3: a child forked after zenoh.open hangs in its own open; the supervisor
    refuses (in a subprocess, so this test process never holds a session)."""
    code = ("import zenoh, json\n"
            "from uavrel.runtime.procs import ProcSpec, Supervisor, zenoh_session_open\n"
            "assert not zenoh_session_open()\n"
            "c = zenoh.Config(); c.insert_json5('mode', '\"peer\"'); c.insert_json5('listen/endpoints', '[]')\n"
            "c.insert_json5('scouting/multicast/enabled', 'false')\n"
            "s = zenoh.open(c)\n"
            "import time; t0 = time.monotonic()\n"      # Zenoh names its runtime threads as they start
            "while not zenoh_session_open() and time.monotonic() - t0 < 10: time.sleep(0.01)\n"
            "print('session seen:', zenoh_session_open())\n"
            "try:\n"
            "    Supervisor().start(ProcSpec('x', ('-',)), fork=lambda: 0)\n"
            "except RuntimeError as exc:\n"
            "    print('refused:', exc)\n"
            "finally:\n"
            "    s.close()\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "session seen: True" in r.stdout, r.stdout
    assert "refused: refusing to fork a process that holds a Zenoh session" in r.stdout


def test_a_session_opened_through_the_bus_counts_whatever_its_threads_are_named(monkeypatch) -> None:
    """The supervisor must refuse to fork after any session: open_bus's own count says so even if
    zenoh's runtime threads were named otherwise."""
    import types

    fake = types.ModuleType("uavrel.net.zenoh_bus")
    fake.sessions_opened = 0
    monkeypatch.setitem(sys.modules, "uavrel.net.zenoh_bus", fake)
    monkeypatch.setattr(procs.os, "listdir", lambda _p: [])       # no thread names to go by
    assert not procs.zenoh_session_open()
    fake.sessions_opened = 1
    assert procs.zenoh_session_open()
