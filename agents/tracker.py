"""Range-only formation tracker as its own process: ``python -m agents.tracker --run-id R --connect tcp/...``.

A read-only listener of a swarm run (2018 paper section V): it
subscribes to the run's radio plane, keeps the UWB ranges that every Init_cmd carries
(``InitCmd.ranges``: the sender's ranges to its neighbours), and once per phase runs
:meth:`uavrel.formation.wckf.WCKFTracker.step` on them, writing the range-only formation
estimate to ``trace/tracker.jsonl``. It never publishes, never registers with the
scheduler and holds no TDMA slot, so a run with or without it sends the same packets.

Choices (ours):
- It hears every Init_cmd Zenoh delivers, like a ground station in range of all UAVs;
  the receiver-side link model of the UAVs (out_of_range, loss) is not applied.
- One period = one phase: the ranges of all Init_cmd of phase i are fused (a pair heard
  from both ends is averaged) and stepped at t = the phase's virtual time (envelope
  ``tv_ns``) once the scheduler's ``close`` of phase i has arrived and every sender it
  lists (``sent``) has been heard (radio and control keys are not ordered with respect to
  each other), or ``missing_wait_s`` after the close, or when a later phase's message
  arrives, or at ``stop``.
- It exits on the scheduler's ``stop``, on SIGINT/SIGTERM, when its parent is gone, or when
  the scheduler's liveliness token stays gone for ``sched_lost_s``.

Records: ``start``; ``formation`` {phase, t_s, n_ranges, n_uavs, compute_s, positions
{id: [x, y, z]} (tracker frame, anchor-free: align to truth by O(3) Procrustes)};
``drop`` {cause: malformed | spoofed | foreign_key}; ``exit`` {reason, steps}.

``uavrel swarm up`` starts it when the scenario sets ``tracker.enabled``
(:func:`uavrel.swarm.tracker_spec`), and the run's summary and table carry its last
estimate against the truth (:func:`uavrel.swarm.tracker_summary`).
"""

from __future__ import annotations

import os

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads()        # before numpy is imported

import argparse  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

from uavrel.net import ctrl  # noqa: E402
from uavrel.runtime.lifecycle import (  # noqa: E402
    EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, ParentWatch, StopFlag, agent_parser, setup_logging,
)
from uavrel.clock import wall_time_s  # noqa: E402
from uavrel.formation.ekf import TRACKING_SIGMA_A_MPS2, tracking_kf  # noqa: E402
from uavrel.formation.wckf import WCKFTracker, WckfConfig  # noqa: E402
from uavrel.net.codec import CodecError, Envelope, decode  # noqa: E402
from uavrel.net.keys import Keys, check_run_id  # noqa: E402
from uavrel.net import auth  # noqa: E402
from uavrel.net.bus import Bus, Event  # noqa: E402
from uavrel.net.zenoh_bus import BusConfig, BusError, open_bus  # noqa: E402
from uavrel.names import log_path, trace_path  # noqa: E402
from uavrel.trace import TraceWriter  # noqa: E402

log = logging.getLogger("agents.tracker")
NAME = "tracker"


@dataclass
class PhaseRanges:
    """The ranges heard in one phase: (min id, max id) -> [sum of d, count]; virtual time."""

    tv_ns: int = 0
    pairs: dict[tuple[int, int], list[float]] = field(default_factory=dict)
    senders: set[int] = field(default_factory=set)

    def add(self, env: Envelope) -> None:
        self.tv_ns = max(self.tv_ns, int(env.tv_ns))
        self.senders.add(int(env.msg.src))
        for r in env.msg.ranges:
            if r.i == r.j or not (r.d_m > 0.0):
                continue
            key = (min(r.i, r.j), max(r.i, r.j))
            acc = self.pairs.setdefault(key, [0.0, 0])
            acc[0] += float(r.d_m)
            acc[1] += 1

    def triples(self) -> list[tuple[int, int, float]]:
        return [(i, j, s / c) for (i, j), (s, c) in sorted(self.pairs.items())]


class TrackerCore:
    """The pure part: Init_cmd envelopes in, one WCKF step per phase, records out."""

    def __init__(self, trace: TraceWriter, cfg: WckfConfig = WckfConfig(),
                 missing_wait_s: float = 2.0) -> None:
        self.trace = trace
        self.wckf = WCKFTracker(cfg)
        self.phases: dict[int, PhaseRanges] = {}
        self.known_ranges: dict[tuple[int, int], float] = {}   # every range heard so far (one period)
        self.closed: dict[int, tuple[set[int], float]] = {}   # phase -> (senders, deadline)
        self.missing_wait_s = missing_wait_s
        self.done_upto = 0            # phases <= this have been stepped (or skipped)
        self.steps = 0
        self.late = 0                 # Init_cmd of a phase already stepped

    def on_init(self, env: Envelope, now_s: float = 0.0) -> None:
        if env.phase <= self.done_upto:
            self.late += 1
            return
        for p in [p for p in self.phases if p < env.phase]:
            self.flush(p)             # a later phase started: the earlier ones are complete
        self.phases.setdefault(env.phase, PhaseRanges()).add(env)
        self.poll(now_s)

    def on_close(self, phase: int, senders: set[int], now_s: float) -> None:
        """The scheduler closed ``phase``; it heard ``senders`` transmit in it."""
        if phase > self.done_upto:
            self.closed[phase] = (set(senders), now_s + self.missing_wait_s)
        self.poll(now_s)

    def poll(self, now_s: float) -> None:
        """Step every closed phase whose senders are all heard or whose wait is over."""
        for p in sorted(self.closed):
            want, deadline = self.closed[p]
            heard = self.phases[p].senders if p in self.phases else set()
            if want <= heard or now_s >= deadline:
                self.flush(p)

    def flush(self, phase: int) -> None:
        """Step WCKF on phase ``phase`` (and any earlier unflushed one), in order."""
        for p in sorted(q for q in self.phases if q <= phase):
            pr = self.phases.pop(p)
            # ranges are static within a period: every range heard so far, newest value per pair
            for i, j, d in pr.triples():
                self.known_ranges[(min(i, j), max(i, j))] = d
            triples = [(i, j, d) for (i, j), d in sorted(self.known_ranges.items())]
            if pr.triples():
                t0 = time.process_time()
                est = self.wckf.step(triples, pr.tv_ns * 1e-9)
                self.steps += 1
                self.trace.write("formation", phase=p, t_s=pr.tv_ns * 1e-9, n_ranges=len(triples),
                                 n_uavs=len(est), senders=sorted(pr.senders),
                                 compute_s=time.process_time() - t0,
                                 positions={str(k): [round(float(x), 4) for x in v] for k, v in sorted(est.items())})
        for q in [q for q in self.closed if q <= phase]:
            del self.closed[q]
        self.done_upto = max(self.done_upto, phase)

    def flush_all(self) -> None:
        if self.phases:
            self.flush(max(self.phases))


class TrackerAgent:
    """Event loop over one :class:`Bus`: radio Init_cmd in, scheduler close/stop for timing."""

    def __init__(self, run_id: str, run_dir: Path, bus: Bus, stop: StopFlag, cfg: WckfConfig,
                 sched_lost_s: float = 10.0, watch_parent: bool = True) -> None:
        self.keys = Keys(run_id)
        self.bus = bus
        self.stop = stop
        self.parent = ParentWatch(watch_parent)
        self.trace = TraceWriter(trace_path(run_dir, NAME))
        self.core = TrackerCore(self.trace, cfg)
        self.drops: Counter[str] = Counter()
        self.sched_lost_s = sched_lost_s
        self.sched_gone_since: float | None = None

    def run(self) -> int:
        self.bus.subscribe(self.keys.radio_all)
        self.bus.subscribe(self.keys.sched_cmd)
        self.bus.subscribe_liveliness(self.keys.alive("sched"))
        self.trace.write("start", who=NAME, pid=os.getpid(), run=self.keys.run)
        while True:
            if self.stop:
                return self._exit("signal", EXIT_INTERRUPTED)
            if self.parent.orphaned():
                return self._exit("parent gone", EXIT_FAILURE)
            if self.sched_gone_since is not None and wall_time_s() - self.sched_gone_since > self.sched_lost_s:
                return self._exit("scheduler gone", EXIT_FAILURE)
            ev = self.bus.recv(0.05)
            self.core.poll(wall_time_s())
            if ev is None:
                continue
            if ev.kind == "alive":
                self.sched_gone_since = None if ev.alive else wall_time_s()
            elif ev.key == self.keys.sched_cmd:
                if self._on_cmd(ev):
                    return self._exit("stop", EXIT_OK)
            else:
                self._on_radio(ev)

    def _on_cmd(self, ev: Event) -> bool:
        """True on ``stop``."""
        try:
            m = ctrl.unpack(ev.payload)
        except ctrl.CtrlError:
            self.drops["ctrl_malformed"] += 1
            return False
        if m["op"] == "close" and isinstance(m.get("i"), int):
            sent = m.get("sent") if isinstance(m.get("sent"), dict) else {}
            self.core.on_close(m["i"], {int(k) for k in sent}, wall_time_s())
        return m["op"] == "stop"

    def _on_radio(self, ev: Event) -> None:
        parsed = self.keys.parse_radio(ev.key)
        if parsed is None:
            self._drop("foreign_key", ev)
            return
        src, kind = parsed
        if kind != "init":
            return
        try:
            env = decode(ev.payload)
        except CodecError as exc:
            self._drop("malformed", ev, detail=str(exc))
            return
        if env.msg.src != src or env.msg.kind != kind:
            self._drop("spoofed", ev)
            return
        self.core.on_init(env, wall_time_s())

    def _drop(self, cause: str, ev: Event, **extra) -> None:
        self.drops[cause] += 1
        self.trace.write("drop", cause=cause, key=ev.key, bytes=len(ev.payload), **extra)

    def _exit(self, reason: str, rc: int) -> int:
        self.core.flush_all()
        self.trace.write("exit", reason=reason, steps=self.core.steps, late=self.core.late,
                         drops=dict(self.drops))
        return rc

    def close(self) -> None:
        self.trace.close()


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = agent_parser("python -m agents.tracker", "Read-only WCKF formation tracker of a uavrel swarm run.")
    p.add_argument("--range-sigma", type=float, default=1.0, help="UWB range noise, metres")
    p.add_argument("--sigma-a", type=float, default=TRACKING_SIGMA_A_MPS2,
                   help="process noise, m/s^2 per axis (default: the tracking benchmark's)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    stop = StopFlag().install()
    setup_logging(a.log_level, log_path(a.run_dir, NAME))
    if not a.connect:
        sys.stderr.write("error: give the router's endpoint with --connect tcp/HOST:PORT\n")
        return EXIT_USAGE
    if not (a.range_sigma > 0 and a.sigma_a > 0):
        sys.stderr.write("error: --range-sigma and --sigma-a must be > 0\n")
        return EXIT_USAGE
    try:
        check_run_id(a.run_id)
        creds = auth.find(a.run_dir, auth.TRACKER_USER, a.credentials, run_id=a.run_id)
        bus = open_bus(BusConfig(a.mode, connect=tuple(a.connect), **auth.bus_fields(creds)), attempts=100)
    except ValueError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return EXIT_USAGE
    except BusError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return EXIT_FAILURE
    cfg = WckfConfig(kf=tracking_kf(a.range_sigma, a.sigma_a))   # the benchmark's filter settings
    agent = None
    try:
        agent = TrackerAgent(a.run_id, a.run_dir, bus, stop, cfg, watch_parent=not a.no_parent_watch)
        return agent.run()
    finally:
        bus.close()
        if agent is not None:
            agent.close()


if __name__ == "__main__":
    sys.exit(main())
