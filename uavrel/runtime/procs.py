"""Process supervisor: start child processes by spec, watch them, stop them by PID.

Every child runs in its own session / process group (``start_new_session``), so a
Ctrl-C at the terminal reaches only the supervisor, which then stops the children in
reverse start order, escalating SIGINT -> SIGTERM -> SIGKILL with timeouts (the whole
stop is bounded, 5 s by default), and records each exit code. Children are only ever
signalled by the PID (and process group) this object started -- never by name.
A child is either an exec'd program (``subprocess.Popen``) or a fork of this process that runs
one function (:func:`fork_child`, the zygote path of :mod:`uavrel.runtime.zygote`); both get the same
session, stdout/stderr redirection, environment and PID bookkeeping. A process is forked only while
it holds no Zenoh session (ZENOH.md section 3: a child forked after ``zenoh.open`` hangs in its own
``open``), which :func:`fork_child` checks.
"""

from __future__ import annotations

import io
import logging
import os
import select
import signal
import subprocess
import sys
import traceback
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from uavrel.clock import sleep_s, wall_time_s

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ProcSpec:
    """A child process described before it runs (printable, testable)."""

    name: str
    argv: tuple[str, ...]
    env: Mapping[str, str] = field(default_factory=dict)   # added to the parent's environment
    log_path: Path | None = None
    cwd: Path | None = None


#: Read ends of the forked children's "in my own session" pipes that are still open here: a child
#: closes its copies of its siblings' at once.
_ACK_FDS: set[int] = set()


class ForkedProcess:
    """The :class:`subprocess.Popen` surface the supervisor uses (``pid``, ``poll``, ``wait``) for a
    child made by :func:`fork_child`; ``returncode`` as Popen gives it (``-N`` for signal N).

    ``ack_fd``: the child writes one byte to it once it leads its own session (it is closed at
    its exit too); :meth:`own_session` waits for that, so that a stop can signal its group."""

    def __init__(self, pid: int, ack_fd: int | None = None) -> None:
        self.pid = pid
        self.returncode: int | None = None
        self._ack = ack_fd

    def own_session(self, timeout_s: float = 0.0) -> bool:
        """Whether the child leads its own session and process group (or has exited)."""
        if self._ack is None:
            return True
        ready, _, _ = select.select([self._ack], [], [], timeout_s)
        if not ready:
            return False
        os.read(self._ack, 1)
        os.close(self._ack)
        _ACK_FDS.discard(self._ack)
        self._ack = None
        return True

    def poll(self) -> int | None:
        self.own_session()
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:       # reaped elsewhere: gone, its code unknown
                self.returncode = -255
                return self.returncode
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else wall_time_s() + timeout
        while self.poll() is None:
            if deadline is not None and wall_time_s() >= deadline:
                raise subprocess.TimeoutExpired(str(self.pid), timeout or 0.0)
            sleep_s(0.01)
        return self.returncode  # type: ignore[return-value]


#: The exit code of a forked child whose function raised (as an uncaught exception exits Python).
FORK_UNCAUGHT = 1


def zenoh_session_open() -> bool:
    """Whether this process has (had) a Zenoh session, and a fork would hang in the child's own
    open: one opened through ``uavrel.net.zenoh_bus.open_bus`` (its count, read without importing
    zenoh into a process that has not), or any other, told by zenoh's Tokio runtime threads
    (``app``, ``acc``, ``net``, ``rx``, ``tx`` ...)."""
    bus = sys.modules.get("uavrel.net.zenoh_bus")
    if bus is not None and getattr(bus, "sessions_opened", 0):
        return True
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return False
    for t in tasks:
        try:
            name = (Path("/proc/self/task") / t / "comm").read_text().strip()
        except OSError:         # a thread that ended since the listing: the others still count
            continue
        if name.startswith(("app-", "acc-", "net-", "rx-", "tx-")):
            return True
    return False


def fork_child(spec: ProcSpec, fn: Callable[[], int]) -> ForkedProcess:
    """Fork this process; the child becomes what :meth:`Supervisor.start` makes of an exec'd program
    (its own session and process group, stdin from /dev/null, stdout and stderr to ``spec.log_path``,
    ``spec.env`` in its environment, its name ``spec.name``) and then runs ``fn`` and exits with its
    return value. It never returns into the caller's stack: whatever ``fn`` raises is printed to its
    log and ends it with :data:`FORK_UNCAUGHT`, through ``os._exit``. Unlike ``Popen(close_fds=True)``
    it keeps the other descriptors the parent holds open (only its siblings' pipes are closed):
    closing descriptors that Python objects of the parent still own would let a later ``close`` of
    such an object hit a descriptor the child reused.

    SIGINT and SIGTERM are blocked from just before the fork until the child has its own session
    and the default handlers (in the parent until the fork returns; the launcher holds them until
    the child is recorded, ``uavrel.swarm._Signals``), so the child never runs the parent's handler. The parent does not wait for the child: :meth:`ForkedProcess.own_session`
    tells when it leads its own process group (:meth:`Supervisor.stop_all` waits for that before it
    signals the group)."""
    if zenoh_session_open():
        raise RuntimeError("refusing to fork a process that holds a Zenoh session (ZENOH.md section 3)")
    out = os.open(os.devnull, os.O_WRONLY)
    if spec.log_path is not None:
        Path(spec.log_path).parent.mkdir(parents=True, exist_ok=True)
        os.close(out)
        out = os.open(spec.log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    r, w = os.pipe()
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()               # not written twice, by the parent and by the child
        except (OSError, ValueError, AttributeError):
            pass                    # a closed or replaced stream has nothing buffered to double
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        pid = os.fork()
        if pid == 0:
            _child(spec, fn, out, r, w, mask)     # never returns
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        os.close(out)
        os.close(w)
    _ACK_FDS.add(r)
    return ForkedProcess(pid, r)


def _child(spec: ProcSpec, fn: Callable[[], int], out: int, r: int, w: int, mask: set) -> None:
    rc = FORK_UNCAUGHT
    try:
        os.close(r)
        for fd in _ACK_FDS:         # the siblings' pipes, open in the parent
            try:
                os.close(fd)
            except OSError:
                pass                # that sibling's pipe is already closed: nothing to release
        _ACK_FDS.clear()
        os.setsid()
        os.write(w, b"1")
        os.close(w)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_DFL)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(out, 1)
        os.dup2(out, 2)
        os.close(null)
        os.close(out)
        # fresh text streams on the new descriptors (the parent's may hold locks of its other threads)
        sys.stdin = open(0, "r", closefd=False)
        sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False), write_through=True, line_buffering=True)
        sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False), write_through=True, line_buffering=True)
        os.environ.update(spec.env)
        if spec.cwd is not None:
            os.chdir(spec.cwd)
        try:
            Path("/proc/self/comm").write_text(spec.name[:15])   # `ps -o comm` tells the agents apart
        except OSError:
            pass                    # only a name for ps; the child runs the same without it
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        rc = fn()
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else FORK_UNCAUGHT)
    except BaseException:
        try:
            traceback.print_exc()
        except BaseException:
            pass                    # a broken log must not stop the child reaching os._exit below
    finally:
        try:
            logging.shutdown()
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:
            pass                    # as above: whatever happens, the child ends through os._exit
        os._exit(rc if isinstance(rc, int) else FORK_UNCAUGHT)


@dataclass
class Child:
    spec: ProcSpec
    popen: subprocess.Popen | ForkedProcess
    started_s: float
    returncode: int | None = None
    stop_signal: str | None = None   # how the supervisor ended it, if it did

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = self.popen.poll()
        return self.returncode


def _signal_group(pid: int, sig: int) -> None:
    """Signal the child's process group (its pgid is its pid), falling back to the pid."""
    try:
        os.killpg(pid, sig)
    except ProcessLookupError:
        return
    except PermissionError:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass                    # it has already exited


def _signal_pid(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass                        # it has already exited


class Supervisor:
    """Owns a set of child processes; a context manager whose exit stops them all."""

    def __init__(self) -> None:
        self.children: list[Child] = []
        self._stopped = False

    def start(self, spec: ProcSpec, fork: Callable[[], int] | None = None) -> Child:
        """Start ``spec``: exec its ``argv``, or with ``fork`` a fork of this process that runs
        ``fork()`` (:func:`fork_child`; ``argv`` then only names what it runs)."""
        if fork is not None:
            fp = fork_child(spec, fork)
            child = Child(spec, fp, wall_time_s())
            self.children.append(child)
            log.debug("forked %s pid %d", spec.name, fp.pid)
            return child
        env = {**os.environ, **spec.env}
        out = subprocess.DEVNULL
        if spec.log_path is not None:
            Path(spec.log_path).parent.mkdir(parents=True, exist_ok=True)
            out = open(spec.log_path, "ab")
        try:
            p = subprocess.Popen(list(spec.argv), env=env, stdin=subprocess.DEVNULL, stdout=out,
                                 stderr=subprocess.STDOUT, start_new_session=True, cwd=spec.cwd)
        finally:
            if out is not subprocess.DEVNULL:
                out.close()
        child = Child(spec, p, wall_time_s())
        self.children.append(child)
        log.debug("started %s pid %d", spec.name, p.pid)
        return child

    def by_name(self, name: str) -> Child | None:
        return next((c for c in self.children if c.spec.name == name), None)

    def running(self) -> list[Child]:
        return [c for c in self.children if c.poll() is None]

    def failed(self) -> list[Child]:
        """Children that exited non-zero without being stopped by us."""
        return [c for c in self.children if c.poll() not in (None, 0) and c.stop_signal is None]

    def wait(self, children: Iterable[Child], timeout_s: float, poll_s: float = 0.05) -> bool:
        """Wait until every child in ``children`` has exited; False on timeout."""
        todo = list(children)
        deadline = wall_time_s() + timeout_s
        while True:
            todo = [c for c in todo if c.poll() is None]
            if not todo:
                return True
            if wall_time_s() >= deadline:
                return False
            sleep_s(poll_s)

    def stop_all(self, total_s: float = 5.0) -> dict[str, int | None]:
        """Stop every running child (reverse start order): SIGINT, then SIGTERM, then SIGKILL.

        The three stages share ``total_s``: 40 % for SIGINT (clean close, traces flushed),
        40 % for SIGTERM and the rest for SIGKILL and reaping. Idempotent.
        """
        stages = ((signal.SIGINT, 0.4), (signal.SIGTERM, 0.4), (signal.SIGKILL, 0.2))
        for sig, share in stages:
            alive = [c for c in reversed(self.children) if c.poll() is None]
            if not alive:
                break
            for c in alive:
                c.stop_signal = c.stop_signal or sig.name
                if isinstance(c.popen, ForkedProcess) and not c.popen.own_session(1.0):
                    _signal_pid(c.pid, sig)         # not (yet) its own group: the process alone
                    continue
                _signal_group(c.pid, sig)
            self.wait(alive, total_s * share)
        self._stopped = True
        return {c.spec.name: c.poll() for c in self.children}

    def returncodes(self) -> dict[str, int | None]:
        return {c.spec.name: c.poll() for c in self.children}

    def __enter__(self) -> "Supervisor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()
