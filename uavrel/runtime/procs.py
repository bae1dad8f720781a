"""Process supervisor: start child processes by spec, watch them, stop them by PID.

Every child runs in its own session / process group (``start_new_session``), so a
Ctrl-C at the terminal reaches only the supervisor, which then stops the children in
reverse start order, escalating SIGINT -> SIGTERM -> SIGKILL with timeouts (the whole
stop is bounded, 5 s by default), and records each exit code. Children are only ever
signalled by the PID (and process group) this object started -- never by name.
Children are spawned, never forked after ``zenoh.open`` (ZENOH.md section 3).
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
from collections.abc import Iterable, Mapping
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


@dataclass
class Child:
    spec: ProcSpec
    popen: subprocess.Popen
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
            pass


class Supervisor:
    """Owns a set of child processes; a context manager whose exit stops them all."""

    def __init__(self) -> None:
        self.children: list[Child] = []
        self._stopped = False

    def start(self, spec: ProcSpec) -> Child:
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
