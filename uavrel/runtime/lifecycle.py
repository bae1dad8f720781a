"""What every swarm process does at its edges: signals, parent watch, logging, exit codes."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
from pathlib import Path

# exit codes shared by the agent, the scheduler and the launcher
EXIT_OK = 0
EXIT_NOT_CONVERGED = 1
EXIT_USAGE = 2
EXIT_FAILURE = 3
EXIT_DROPPED = 4
EXIT_INTERRUPTED = 130


def agent_parser(prog: str, description: str, run_dir_required: bool = False,
                 client: bool = True) -> argparse.ArgumentParser:
    """The options every swarm process takes: its run, where it writes, how it is supervised;
    with ``client`` also how it reaches the router (``--connect``, ``--mode``)."""
    p = argparse.ArgumentParser(prog=prog, description=description)
    p.add_argument("--run-id", required=True)
    if run_dir_required:
        p.add_argument("--run-dir", type=Path, required=True)
    else:
        p.add_argument("--run-dir", type=Path, default=Path("."), help="where trace/ and logs/ go")
    p.add_argument("--credentials", type=Path, default=None,
                   help="this process's credentials file (default RUN_DIR/auth/<name>.json, written by the launcher)")
    if client:
        p.add_argument("--connect", action="append", default=[], help="Zenoh endpoint of the router (repeatable)")
        p.add_argument("--mode", default="client", choices=["client", "peer"])
    p.add_argument("--no-parent-watch", action="store_true")
    p.add_argument("--log-level", default="INFO")
    return p


class StopFlag:
    """Set by SIGINT / SIGTERM (or by the code); the main loop checks it between events."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal: str | None = None

    def install(self) -> "StopFlag":
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)
        return self

    def _handler(self, signum: int, _frame: object) -> None:
        self.signal = signal.Signals(signum).name
        self.event.set()

    def set(self) -> None:
        self.event.set()

    def __bool__(self) -> bool:
        return self.event.is_set()


class ParentWatch:
    """True once the process that started us is gone (we were re-parented): no orphans."""

    def __init__(self, enabled: bool = True) -> None:
        self.ppid = os.getppid()
        self.enabled = enabled and self.ppid != 1

    def orphaned(self) -> bool:
        return self.enabled and os.getppid() != self.ppid


def setup_logging(level: str, log_file: Path | None = None) -> None:
    """Process entry points configure logging (library code never does)."""
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    if log_file is not None:
        try:
            Path(log_file).parent.mkdir(parents=True, exist_ok=True)
            handlers = [logging.FileHandler(log_file)]
        except OSError as exc:     # a full disk or a read-only run dir: the process still reports its
            # fault in one line where it happens (its trace), so logging goes to stderr instead
            sys.stderr.write(f"warning: cannot open the log {log_file} ({exc.strerror or exc}); logging to stderr\n")
    # force: a forked agent (uavrel.runtime.zygote) inherits its launcher's root handlers, if any
    logging.basicConfig(level=getattr(logging, level.upper(), logging.INFO), handlers=handlers, force=True,
                        format="%(asctime)s %(process)d %(name)s %(levelname)s %(message)s")
