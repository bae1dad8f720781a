"""The scheduler service: ``python -m agents.scheduler --run-dir D --run-id R``.

The process around :class:`uavrel.runtime.scheduler.Scheduler` (the phase protocol, the TDMA
MAC and the clock, docs/RUNTIME.md): it is the run's Zenoh router, listening on a port the OS
picks; the real locator is read back from the admin space and written to ``D/sched.json``, which
the launcher polls. Signals and a vanished launcher stop it (no orphans).
"""

from __future__ import annotations

from uavrel.blas import pin_blas_threads

pin_blas_threads()        # before numpy is imported

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from uavrel.clock import sleep_s, wall_time_s  # noqa: E402
from uavrel.net import auth  # noqa: E402
from uavrel.net.keys import Keys  # noqa: E402
from uavrel.net.zenoh_bus import BusConfig, BusError, open_bus  # noqa: E402
from uavrel.runtime.lifecycle import (  # noqa: E402
    EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_USAGE, ParentWatch, StopFlag, agent_parser, setup_logging,
)
from uavrel.runtime.scheduler import Scheduler, SchedulerError  # noqa: E402
from uavrel.scenario import ScenarioError, load_scenario  # noqa: E402
from uavrel.names import LOCATOR_FILE, log_path, trace_path  # noqa: E402
from uavrel.trace import TraceWriter  # noqa: E402


def checker(stop: StopFlag, parent: ParentWatch):
    """What the scheduler checks while it waits: a signal, or the launcher gone (no orphans)."""
    def check() -> None:
        if stop:
            raise SchedulerError(f"interrupted ({stop.signal or 'stop'})")
        if parent.orphaned():
            raise SchedulerError("the launcher is gone")
    return check


def wait_for_file(path: Path, timeout_s: float, stop: StopFlag, parent: ParentWatch) -> bool:
    """Wait until ``path`` exists (True), or ``timeout_s`` passes, a signal arrives or the launcher
    is gone (False). Why: the launcher starts this process before it measures every UAV, so that
    this interpreter's imports run on the other core meanwhile, and writes the scenario file once
    it has measured (uavrel/swarm.py); a wait of 0 looks once."""
    deadline = wall_time_s() + timeout_s
    while not path.exists():
        if stop or parent.orphaned() or wall_time_s() >= deadline:
            return False
        sleep_s(0.02)
    return True


def write_locators(path: Path, locators: list[str], run_id: str) -> None:
    """Atomically: the launcher polls for this file."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"run_id": run_id, "locators": locators, "pid": os.getpid()}))
    os.replace(tmp, path)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = agent_parser("python -m agents.scheduler", "Scheduler of a uavrel swarm.", run_dir_required=True,
                     client=False)
    p.add_argument("--scenario", type=Path, default=None, help="default: RUN_DIR/scenario.yaml")
    p.add_argument("--listen", action="append", default=[], help="default tcp/127.0.0.1:0 (repeatable)")
    p.add_argument("--connect", action="append", default=[], help="other routers to link to (repeatable)")
    p.add_argument("--lease-ms", type=int, default=None)
    p.add_argument("--register-timeout", type=float, default=120.0)
    p.add_argument("--phase-timeout", type=float, default=60.0)
    p.add_argument("--wait-scenario", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds for the scenario file to appear (the launcher writes it "
                        "after this process has started)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    stop = StopFlag().install()
    setup_logging(a.log_level, log_path(a.run_dir, "scheduler"))
    parent = ParentWatch(not a.no_parent_watch)
    path = a.scenario or a.run_dir / "scenario.yaml"
    if not wait_for_file(path, a.wait_scenario, stop, parent) and (stop or parent.orphaned()):
        return EXIT_INTERRUPTED
    try:
        keys = Keys(a.run_id)
        scenario = load_scenario(path)
        creds = auth.find(a.run_dir, auth.SCHED_USER, a.credentials, run_id=a.run_id)
        cfg = BusConfig("router", listen=tuple(a.listen or ["tcp/127.0.0.1:0"]), connect=tuple(a.connect),
                        lease_ms=a.lease_ms, adminspace=True, **auth.bus_fields(creds, "scheduler"))
        bus = open_bus(cfg, attempts=3)
    except (ScenarioError, BusError, ValueError) as exc:
        sys.stderr.write(f"error: {exc}\n")
        return EXIT_USAGE
    try:
        trace = TraceWriter(trace_path(a.run_dir, "scheduler"))
    except OSError as exc:
        bus.close()
        sys.stderr.write(f"scheduler: cannot open its trace: {exc}\n")
        return EXIT_FAILURE
    try:
        sched = Scheduler(scenario, keys, bus, trace, a.register_timeout, a.phase_timeout,
                          check=checker(stop, parent))
        sched.creds = creds
        sched.declare()
        locs = bus.locators()
        if not locs:
            raise SchedulerError("could not read back the router's listen locators")
        write_locators(a.run_dir / LOCATOR_FILE, locs, a.run_id)
        return sched.run()
    except SchedulerError as exc:
        trace.write("sched_error", error=str(exc))
        sys.stderr.write(f"scheduler: {exc}\n")
        return EXIT_INTERRUPTED if stop else EXIT_FAILURE
    except OSError as exc:      # its trace or sched.json on a full disk: one line, no traceback
        sys.stderr.write(f"scheduler: {exc}\n")
        return EXIT_FAILURE
    finally:
        bus.close()
        trace.close()


if __name__ == "__main__":
    sys.exit(main())
