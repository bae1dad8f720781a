"""Shared helpers of the real-process swarm tests: run the CLI in a subprocess, bounded."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from uavrel.blas import blas_env
from uavrel.faults import our_process_alive
from uavrel.lie import Pose, geodesic_deg
from uavrel.rundir import read_traces
from uavrel.trace import read_trace

ENV = {**os.environ, **blas_env()}
QUICKSTART = Path(__file__).resolve().parents[1] / "scenarios" / "quickstart.yaml"
SCENARIOS = QUICKSTART.parent


def start(args: list[str], sigint_ignored: bool = False) -> subprocess.Popen:
    """Start ``python -m uavrel.cli ARGS`` in its own process group (``sigint_ignored``: with
    SIGINT ignored from the start, as a non-interactive shell starts its ``&`` jobs)."""
    pre = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if sigint_ignored else None
    return subprocess.Popen([sys.executable, "-m", "uavrel.cli", *args], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=pre)


def run_pids(run: Path) -> dict[str, int]:
    """The PIDs a launcher recorded for ``run``: its agents (the scheduler's register events) and
    its scheduler (sched.json). Empty while nothing is recorded yet."""
    out: dict[str, int] = {}
    trace = run / "trace" / "scheduler.jsonl"
    if trace.exists():
        out.update({f"uav-{e['uav']:03d}": e["pid"] for e in read_trace(trace) if e.get("ev") == "register"})
    try:
        out["scheduler"] = json.loads((run / "sched.json").read_text())["pid"]
    except (FileNotFoundError, ValueError, KeyError):
        return out        # the scheduler has not written sched.json yet (or is mid-write)
    return out


def kill_run(p: subprocess.Popen, run: Path | None = None) -> None:
    """SIGKILL a launcher of :func:`start` and every child it recorded for ``run`` that still
    lives. Children run in their own sessions, so killing the launcher's group alone leaves them
    orphaned when a test fails before the launcher has stopped them (a SIGSTOPped agent, say)."""
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)
    for pid in (run_pids(run) if run is not None else {}).values():
        if our_process_alive(pid):
            os.kill(pid, signal.SIGKILL)


def finish(p: subprocess.Popen, timeout_s: float = 120.0, run: Path | None = None) -> subprocess.CompletedProcess:
    """Wait for a process of :func:`start`; on timeout it and the children recorded for ``run``
    are killed."""
    try:
        out, err = p.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        kill_run(p, run)
        out, err = p.communicate()
        raise AssertionError(f"{' '.join(p.args)} timed out\n{out}\n{err}") from None
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def uavrel(args: list[str], timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """Run ``python -m uavrel.cli ARGS`` to the end, bounded."""
    return finish(start(args), timeout_s)


def summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


def events(run: Path) -> list[dict]:
    return read_traces(run)


def state_gap(a: dict, b: dict) -> tuple[float, float]:
    """Largest translation (m) and rotation (rad) difference between two summaries' states."""
    assert set(a["states"]) == set(b["states"])
    dt = dr = 0.0
    for k in a["states"]:
        pa, pb = Pose.from_dict(a["states"][k]), Pose.from_dict(b["states"][k])
        dt = max(dt, float(np.linalg.norm(pa.t - pb.t)))
        dr = max(dr, float(np.radians(geodesic_deg(pa.R, pb.R))))
    return dt, dr


def pid_alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie. A process can go between the open and the read
    of its stat file (ProcessLookupError then)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ", 1)[1][0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


def sched_events(run: Path) -> list[dict]:
    """The scheduler's trace records so far (none before it has written any)."""
    p = run / "trace" / "scheduler.jsonl"
    return list(read_trace(p)) if p.exists() else []


def wait_for(pred, timeout_s: float, what: str):
    """Poll ``pred`` until it returns something truthy (returned), or fail the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


# ------------------------------------------------- a second "host": a network namespace over veth
import shutil  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from dataclasses import dataclass  # noqa: E402


def ip(*args: str) -> subprocess.CompletedProcess:
    """Run ``ip ARGS``, bounded."""
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


@dataclass(frozen=True)
class NetnsHost:
    """A network namespace ``ns`` joined to this one by a veth pair: ``host_ip`` on this side's end
    ``host_dev``, ``far_ip`` inside; the namespace's own loopback is up."""

    ns: str
    host_ip: str
    far_ip: str
    host_dev: str

    def link(self, up: bool) -> None:
        """Take the link between the two hosts down (a partition) or back up."""
        r = ip("link", "set", self.host_dev, "up" if up else "down")
        if r.returncode != 0:
            raise AssertionError(f"ip link set {self.host_dev}: {r.stderr.strip()}")


@contextmanager
def netns_host(subnet: int = 214):
    """A :class:`NetnsHost` (10.<subnet>.X.1 here, .2 inside, X from the PID), set up as
    tests/test_swarm_multihost.py does and removed on exit; skips the test where ``ip netns`` is
    missing or not permitted."""
    import pytest

    if shutil.which("ip") is None:
        pytest.skip("the `ip` tool is not installed")
    pid = os.getpid()
    x = pid % 250 + 1
    ns, a, b = f"uavrel-f{pid}", f"uvfA{pid % 100000}", f"uvfB{pid % 100000}"
    r = ip("netns", "add", ns)
    if r.returncode != 0:
        pytest.skip(f"ip netns not permitted here: {r.stderr.strip()}")
    try:
        for cmd in (["link", "add", a, "type", "veth", "peer", "name", b],
                    ["link", "set", b, "netns", ns],
                    ["addr", "add", f"10.{subnet}.{x}.1/24", "dev", a],
                    ["link", "set", a, "up"],
                    ["netns", "exec", ns, "ip", "addr", "add", f"10.{subnet}.{x}.2/24", "dev", b],
                    ["netns", "exec", ns, "ip", "link", "set", b, "up"],
                    ["netns", "exec", ns, "ip", "link", "set", "lo", "up"]):
            r = ip(*cmd)
            if r.returncode != 0:
                pytest.skip(f"cannot set up the veth pair: ip {' '.join(cmd)}: {r.stderr.strip()}")
        yield NetnsHost(ns, f"10.{subnet}.{x}.1", f"10.{subnet}.{x}.2", a)
    finally:
        ip("link", "del", a)
        ip("netns", "del", ns)


def wait_json(path: Path, timeout_s: float, procs: tuple = ()) -> dict:
    """The JSON in ``path`` once it exists (written atomically by its producer); fails the test
    when one of ``procs`` exits first or after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists():
            return json.loads(path.read_text())
        for p in procs:
            assert p.poll() is None, f"{p.args} exited with {p.returncode}"
        time.sleep(0.05)
    raise AssertionError(f"no {path}")


@dataclass
class FarHost:
    """The processes of a run's second host: its router and its agents (by UAV id)."""

    router: subprocess.Popen
    agents: dict[int, subprocess.Popen]

    def pids(self) -> dict[str, int]:
        return {"far-router": self.router.pid, **{f"far-uav-{i:03d}": p.pid for i, p in self.agents.items()}}

    def procs(self) -> list[subprocess.Popen]:
        return [*self.agents.values(), self.router]


def start_far_host(run: Path, host: NetnsHost, uavs: list[int], workdir: Path,
                   agent_args: tuple[str, ...] = (), launcher: subprocess.Popen | None = None) -> FarHost:
    """Inside ``host``'s namespace, as tests/test_swarm_multihost.py does: a router linked to the
    scheduler's locator on ``host.host_ip`` (authenticated with ``run/auth/router.json``), then
    agents ``uavs`` as its clients on the namespace's loopback. ``ip netns exec`` execs the
    command, so each Popen's PID is the process's own. Their stdout and stderr go to
    ``workdir/far-*.out``. ``launcher``: fail at once should it exit before its scheduler listens."""
    info = wait_json(run / "sched.json", 60, (launcher,) if launcher is not None else ())
    far = [x for x in info["locators"] if host.host_ip in x]
    assert far, info
    loc_file = workdir / "router-b.json"

    def spawn(name: str, argv: list[str]) -> subprocess.Popen:
        with open(workdir / f"far-{name}.out", "wb") as out:
            return subprocess.Popen(["ip", "netns", "exec", host.ns, sys.executable, *argv], env=ENV,
                                    stdout=out, stderr=subprocess.STDOUT, start_new_session=True)

    router = spawn("router", ["-m", "agents.router", "--connect", far[0], "--locator-file", str(loc_file),
                              "--no-parent-watch", "--credentials", str(run / "auth" / "router.json")])
    fh = FarHost(router, {})
    try:
        rinfo = wait_json(loc_file, 30, (router,))
        loc_b = [x for x in rinfo["locators"] if "127.0.0.1" in x][0]
        for i in uavs:
            fh.agents[i] = spawn(f"uav-{i:03d}", ["-m", "agents.uav", "--run-id", info["run_id"], "--uav", str(i),
                                                 "--connect", loc_b, "--run-dir", str(run), "--no-parent-watch",
                                                 *agent_args])
    except BaseException:
        stop_procs(fh.procs())
        raise
    return fh


def stop_procs(procs: list[subprocess.Popen], timeout_s: float = 5.0) -> None:
    """End the given processes by their PIDs (SIGCONT first, in case one is frozen; SIGTERM, then
    SIGKILL after ``timeout_s``) and reap them."""
    for p in procs:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGCONT)
            os.kill(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            os.kill(p.pid, signal.SIGKILL)
            p.wait(timeout_s)


# ------------------------------------------------------------------ applying a fault schedule
def apply_faults(faults: list, launcher: subprocess.Popen, pids: dict[str, int],
                 host: NetnsHost | None = None) -> list:
    """Apply ``faults`` (uavrel.faults.Fault: kill, pause, partition) at their ``at_s`` after now,
    by PID (``pids``: ``uav-NNN`` -> PID) and, for a partition, by taking ``host``'s link down and
    ``hold_s`` later up again; returns the applied faults with their wall-clock times (a loss burst
    is a scenario override, applied from the start). A kill, pause or partition due after the
    launcher exited, or on a UAV already gone, is not applied; a pause and a partition once applied
    are always ended (SIGCONT, link up), also when this raises."""
    from dataclasses import replace

    applied = [replace(f, applied_ns=time.time_ns()) for f in faults if f.kind == "loss"]
    steps = []                       # (time, order, action, fault): a pause or partition also ends
    for f in faults:
        if f.kind in ("kill", "pause", "partition"):
            steps.append((f.at_s, 1, f.kind, f))
            if f.kind in ("pause", "partition"):
                steps.append((f.at_s + f.hold_s, 0, "end", f))
    steps.sort(key=lambda s: (s[0], s[1]))
    if any(f.kind == "partition" for f in faults) and host is None:
        raise ValueError("a partition needs the second host's link")
    done: dict[int, object] = {}
    stopped: dict[int, int] = {}     # uav -> pid, SIGSTOPped and not yet resumed
    cut = False
    t0 = time.monotonic()
    try:
        for at, _, action, f in steps:
            time.sleep(max(0.0, t0 + at - time.monotonic()))
            if action == "end":
                if f.kind == "partition" and cut and id(f) in done:
                    host.link(up=True)
                    cut = False
                    done[id(f)] = replace(done[id(f)], resumed_ns=time.time_ns())   # up again by here
                elif f.kind == "pause" and f.uav in stopped:
                    pid = stopped.pop(f.uav)
                    if pid_alive(pid):
                        os.kill(pid, signal.SIGCONT)
                    done[id(f)] = replace(done[id(f)], resumed_ns=time.time_ns())
                continue
            if launcher.poll() is not None:
                continue                  # the run is over: not applied
            if action == "partition":
                t = time.time_ns()        # the link goes down during the command that follows
                host.link(up=False)
                cut = True
                done[id(f)] = replace(f, applied_ns=t)
                continue
            pid = pids[f"uav-{f.uav:03d}"]
            if not our_process_alive(pid):
                continue                  # that UAV is gone already
            os.kill(pid, signal.SIGKILL if action == "kill" else signal.SIGSTOP)
            done[id(f)] = replace(f, applied_ns=time.time_ns())
            if action == "pause":
                stopped[f.uav] = pid
    finally:
        if cut:
            host.link(up=True)
        for pid in stopped.values():
            if pid_alive(pid):
                os.kill(pid, signal.SIGCONT)
    return sorted(applied + list(done.values()), key=lambda f: f.at_s)


def kill_recorded(run: Path, extra: dict[str, int] | None = None) -> None:
    """SIGKILL every process recorded for ``run`` (:func:`run_pids`) and every PID in ``extra``
    that still runs one of our programs: the clean-up after a run whose launcher has exited."""
    for pid in {**run_pids(run), **(extra or {})}.values():
        if our_process_alive(pid):
            os.kill(pid, signal.SIGKILL)
