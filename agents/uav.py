"""One UAV as its own OS process: ``python -m agents.uav --run-id R --uav 3 --connect tcp/...``.

The process around :class:`uavrel.runtime.agent.UavAgent` (the UAV's side of the phase
protocol, docs/RUNTIME.md): it opens its own Zenoh session (a client of the scheduler's router
by default) with the run's credentials, writes its trace file, and runs the agent's events until
the agent is done, a signal arrives or the launcher is gone.
"""

from __future__ import annotations

from uavrel.blas import pin_blas_threads

pin_blas_threads()        # before numpy is imported

import argparse  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402

from uavrel.net import auth  # noqa: E402
from uavrel.net.keys import check_run_id  # noqa: E402
from uavrel.net.zenoh_bus import BusConfig, BusError, ZenohBus, open_bus  # noqa: E402
from uavrel.runtime.agent import AgentError, AgentOptions, UavAgent  # noqa: E402
from uavrel.runtime.lifecycle import (  # noqa: E402
    EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_USAGE, ParentWatch, StopFlag, agent_parser, setup_logging,
)
from uavrel.runtime.zygote import Known  # noqa: E402
from uavrel.names import log_path, trace_path  # noqa: E402
from uavrel.trace import TraceWriter  # noqa: E402

log = logging.getLogger("agents.uav")

#: How long the loop waits for an event before it looks at the signal flag, the parent and the
#: agent's own deadlines (``UavAgent.poll``: waits of seconds). Every event ends the wait at once,
#: so only the idle wake-ups depend on it: about 150 us of CPU each on the loaded 2-core host,
#: which at a 50 ms wait made 0.3 of a core for a 100-UAV swarm doing nothing.
IDLE_WAIT_S = 0.25


def serve(agent: UavAgent, bus: ZenohBus, stop: StopFlag, parent: ParentWatch, known: Known | None = None) -> int:
    """The process's loop: register, then every event from the session until the agent is done,
    a signal arrives or the launcher is gone. ``known``: the scenario and the sensors' read-only
    parts its zygote built (:mod:`uavrel.runtime.zygote`), for :meth:`UavAgent.join`."""
    agent.start()
    agent.join(known)
    for ev in agent.early:
        if (rc := agent.handle(ev)) is not None:
            return rc
    agent.early = []
    while True:
        if stop:
            agent.rec.exit("signal", signal=stop.signal)
            return EXIT_INTERRUPTED
        if parent.orphaned():
            agent.rec.exit("parent gone")
            return EXIT_FAILURE
        # radio messages wake the loop only while the agent waits for them (UavAgent.awaiting_radio)
        ev = bus.recv(IDLE_WAIT_S, wake_all=agent.awaiting_radio())
        rc = agent.handle(ev) if ev is not None else agent.poll()
        if rc is not None:
            return rc


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = agent_parser("python -m agents.uav", "One UAV of a uavrel swarm.")
    p.add_argument("--uav", type=int, required=True)
    p.add_argument("--lease-ms", type=int, default=None)
    p.add_argument("--register-timeout", type=float, default=120.0)
    return p.parse_args(argv)


def main(argv: list[str] | None = None, known: Known | None = None) -> int:
    """The process: ``argv`` as on the command line; ``known`` as for :func:`serve` (a forked agent
    gets it from its zygote, an exec'd one builds everything from the scheduler's scenario)."""
    a = parse_args(argv)
    stop = StopFlag().install()
    if a.uav < 1:
        sys.stderr.write(f"error: --uav must be >= 1 (got {a.uav})\n")
        return EXIT_USAGE
    if not a.connect:
        sys.stderr.write("error: give the router's endpoint with --connect tcp/HOST:PORT\n")
        return EXIT_USAGE
    try:        # the arguments and credentials first: a mistake leaves no logs/ behind
        check_run_id(a.run_id)
        creds = auth.find(a.run_dir, a.uav, a.credentials, run_id=a.run_id)
        cfg = BusConfig(a.mode, connect=tuple(a.connect), lease_ms=a.lease_ms, **auth.bus_fields(creds))
        opts = AgentOptions(a.uav, a.run_id, register_timeout_s=a.register_timeout, uav_key=creds.uav_key)
    except ValueError as exc:      # KeyspaceError, BusConfig's BusError is a RuntimeError
        sys.stderr.write(f"error: {exc}\n")
        return EXIT_USAGE
    setup_logging(a.log_level, log_path(a.run_dir, a.uav))
    try:
        bus = open_bus(cfg, attempts=100)
    except ValueError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return EXIT_USAGE
    except BusError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return EXIT_FAILURE
    agent = None
    try:
        agent = UavAgent(opts, bus, TraceWriter(trace_path(a.run_dir, a.uav)), interrupted=lambda: bool(stop))
        return serve(agent, bus, stop, ParentWatch(not a.no_parent_watch), known)
    except AgentError as exc:
        log.error("%s", exc)
        if agent is not None:
            agent.rec.exit(str(exc))
        sys.stderr.write(f"uav {a.uav}: {exc}\n")
        return EXIT_FAILURE if not stop else EXIT_INTERRUPTED
    except OSError as exc:      # its trace on a full disk (uavrel.trace.TraceError), ...: one line
        sys.stderr.write(f"uav {a.uav}: {exc}\n")
        return EXIT_FAILURE
    finally:
        bus.close()
        if agent is not None:
            agent.close()


if __name__ == "__main__":
    sys.exit(main())
