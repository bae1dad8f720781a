"""One UAV's side of the phase protocol, over any :class:`~uavrel.net.bus.Bus` (docs/RUNTIME.md).

The agent registers with the scheduler (which answers with the resolved scenario, so an agent
on another host needs only the run id and an endpoint), computes its own measurements from the
deterministic world, and then follows the scheduler's phases:

``phase``  -> :meth:`Node.begin_phase`; ``begun`` (will it transmit) to the scheduler;
``grant``  -> in its own TDMA slot (a grant comes to the slot's senders only, on their own
              keys), transmit the encoded radio message;
``close``  -> once every radio message the scheduler saw in the phase from a UAV it listens to
              is here, the receiver-side link model decides delivery, :meth:`Node.end_phase`
              absorbs what was delivered, and the ``report`` goes to the scheduler;
``drop``   -> a UAV the scheduler dropped: this agent exits if it is itself, and otherwise
              stops waiting for that UAV's messages (:meth:`UavAgent._owed`);
``stop``   -> final state to the trace; :meth:`UavAgent.handle` returns the exit code.

An agent listens only to the radio keys of the UAVs the link model puts within its range in
some period of the run (:meth:`UavAgent._radio_sources`), so a radio message wakes only the
processes that can hear it; a message the close lists from any other UAV is out of range by
construction and traced as such without being received (:meth:`UavAgent._unheard`).

Every radio packet sent, received and dropped (with its cause) is traced, as is every
phase's state, objective and compute time. Malformed or foreign bytes are counted and
dropped, never fatal. The class knows no transport, process or signal: ``python -m
agents.uav`` runs it over a Zenoh session in its own process, ``uavrel sim`` runs one per UAV
over the in-memory bus of one process (:mod:`uavrel.runtime.memory`), with the same code.
"""

from __future__ import annotations

import logging
import os
import resource
import secrets
import socket
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import yaml

from uavrel.clock import wall_time_ns, wall_time_s
from uavrel.net import auth, ctrl
from uavrel.net.bus import Bus, Event, memo
from uavrel.net.codec import CodecError, Envelope, Header, decode_header, decode_message, encode
from uavrel.net.keys import Keys
from uavrel.net.link import LinkModel
from uavrel.runtime.events import AgentEvents
from uavrel.runtime.lifecycle import EXIT_DROPPED, EXIT_FAILURE, EXIT_OK
from uavrel.runtime.record import OUT_OF_RANGE
from uavrel.runtime.tracing import Trace
from uavrel.scenario import Scenario, parse_scenario
from uavrel.schemes.assembly import make_node, node_edges, online_periods, stop_reason
from uavrel.schemes.node import Node
from uavrel.schemes.schedule import LTI_KINDS, Phase, PhaseKind
from uavrel.sensors.suite import SensorSuite
from uavrel.trace import TraceError

log = logging.getLogger("uavrel.runtime.agent")


class AgentError(RuntimeError):
    """The agent cannot go on; the message is one line."""


class _Refused(Exception):
    """A well-formed control message the agent does not act on (``cause``: how it is counted)."""

    def __init__(self, cause: str, detail: str) -> None:
        super().__init__(detail)
        self.cause = cause


#: A phase command is accepted only for the next phase index (a jump, ``phase i = 1e9``, is refused).
PHASE_WINDOW = 1
#: Copies kept per sender and phase (distinct envelopes; a flood past this is dropped as ``flood``).
MAX_COPIES = 4


@dataclass
class _Rx:
    env: Header             # the checked header; the body is decoded only if the link model delivers it
    n_bytes: int
    rx_wall_ns: int
    payload: bytes = b""    # the bytes as received: a byte-identical repeat is a replay
    ev: Event | None = None     # the event it came in (its memo holds the decoded body)


@dataclass
class _PhaseState:
    phase: Phase
    vms: float
    pending: bytes | None = None          # encoded radio message waiting for the slot grant
    pending_kind: str = ""
    sent_seq: int | None = None
    close: dict | None = None
    close_deadline_s: float = 0.0
    rx: dict[int, list[_Rx]] = field(default_factory=dict)


@dataclass(frozen=True)
class AgentOptions:
    uav: int
    run_id: str
    register_timeout_s: float = 120.0
    #: how long after the close to wait for a radio message the scheduler saw from a UAV it has
    #: since dropped; a live sender's message is waited for without a limit (:meth:`UavAgent._owed`)
    missing_wait_s: float = 5.0
    sched_lost_s: float = 10.0           # exit if the scheduler's token stays gone this long
    uav_key: bytes | None = field(default=None, repr=False)   # proves registration as this UAV


class UavAgent:
    """One UAV's protocol handler: :meth:`start`, :meth:`join`, then :meth:`handle` every event
    and :meth:`poll` between events, until one of them returns the exit code.

    ``clock`` gives seconds for deadlines (monotonic in a process, the hub's clock in memory),
    ``clock_ns`` the time stamp an envelope carries (nanoseconds since the epoch, as the bus
    stamps what arrives, so ``lat_wall_ms`` is receive minus send); ``interrupted`` tells a
    blocking registration to give up (a signal arrived)."""

    def __init__(self, opts: AgentOptions, bus: Bus, trace: Trace, clock: Callable[[], float] = wall_time_s,
                 interrupted: Callable[[], bool] = lambda: False,
                 clock_ns: Callable[[], int] = wall_time_ns) -> None:
        self.o = opts
        self.me = opts.uav
        self.keys = Keys(opts.run_id)
        self._grant_key = self.keys.sched_grant(opts.uav)
        self.bus = bus
        self.trace = trace
        self.rec = AgentEvents(trace, opts.uav)
        self.clock = clock
        self._ns = clock_ns
        self.interrupted = interrupted
        self.drops: Counter[str] = Counter()
        self.ctrl_rx: Counter[str] = Counter()
        self.ctrl_tx: Counter[str] = Counter()
        self.seq = 0
        self.cur: _PhaseState | None = None
        self.last_phase = 0
        self.future: dict[int, list[tuple[Event, Header]]] = {}
        self.dropped: set[int] = set()        # UAVs the scheduler dropped from the schedule
        self.node: Node | None = None
        self.scenario: Scenario | None = None
        self.link: LinkModel | None = None
        self.sched_alive = False
        self.sched_gone_since: float | None = None
        self.early: list[Event] = []          # heard while registering; handle them after join()
        self.lti_pose = None                  # this UAV's pose at the end of LTI
        self.suite: SensorSuite | None = None
        self.period = 0                       # the estimation period (motion.periods; schemes/online.py)
        self.heard = 0                        # radio messages delivered to it in this period
        self.history: list = []               # its end-of-period estimates while carried over
        #: the UAVs whose radio keys it subscribed to (None: the whole radio plane; _radio_sources)
        self.sources: frozenset[int] | None = None

    # --------------------------------------------------------------- control plane
    def _send_ctrl(self, what: str, op: str, **fields) -> None:
        data = ctrl.pack(op, uav=self.me, **fields)
        self.bus.put(self.keys.uav_ctrl(self.me, what), data)
        self.ctrl_tx[op] += 1
        self.rec.ctrl("tx", op, len(data), fields.get("i"))

    def _query(self, op: str, timeout_s: float) -> dict:
        """Ask the scheduler (retrying until it answers): registration and readiness."""
        deadline = self.clock() + timeout_s
        while not self.interrupted():
            payload = self._query_payload(op)      # a fresh nonce per attempt: retries are no replays
            for raw in self.bus.query(self.keys.sched_register, payload, timeout_s=1.0):
                self.ctrl_tx[op] += 1
                try:
                    rep = ctrl.reply_from(ctrl.unpack(raw), op)
                except ctrl.CtrlError as exc:
                    self._ctrl_drop("ctrl_malformed", f"{op} reply: {exc}", len(raw))
                    continue
                if not rep.get("ok"):
                    raise AgentError(f"scheduler refused {op}: {rep['error']}")
                self.rec.ctrl("rx", f"{op}_ack", len(raw))
                return rep
            if self.clock() > deadline:
                raise AgentError(f"no scheduler answered on {self.keys.sched_register} within {timeout_s:.0f} s")
            self._drain_nonblocking()
        raise AgentError("interrupted")

    def _query_payload(self, op: str) -> bytes:
        pid, proof = os.getpid(), {}
        if self.o.uav_key is not None:
            nonce = secrets.token_bytes(16)
            proof = {"nonce": nonce, "proof": auth.register_proof(self.o.uav_key, self.o.run_id, self.me, op, pid,
                                                                    nonce)}
        return ctrl.pack(op, uav=self.me, pid=pid, host=socket.gethostname(), **proof)

    def _drain_nonblocking(self) -> None:
        """Handle what arrived while waiting for a query (liveliness only at that stage)."""
        while (ev := self.bus.recv(0.0)) is not None:
            if ev.kind == "alive":
                self._on_alive(ev)
            else:
                self.early.append(ev)

    # ------------------------------------------------------------------- set-up
    def start(self) -> None:
        """The control subscriptions and the liveliness token, before anything is asked (the radio
        subscriptions need the scenario: :meth:`join`)."""
        k = self.keys
        self.bus.subscribe(k.sched_cmd)
        self.bus.subscribe(k.sched_grant(self.me))
        self.bus.subscribe_liveliness(k.alive("sched"))
        self.bus.declare_token(k.alive(self.me))
        self.trace.write("start", uav=self.me, pid=os.getpid(), run=k.run, host=socket.gethostname(),
                         zid=self.bus.zid())

    def join(self, known: "tuple[str, Scenario, SensorSuite] | None" = None) -> None:
        """Register (the scheduler answers with the scenario), build the sensors and the estimator,
        report ready. ``known``: a scenario, its YAML and a sensor suite already built for its
        world and sensors, used when the scheduler's scenario is exactly that one (in memory,
        every agent of every configuration shares one suite and no agent parses YAML)."""
        reg = self._query("register", self.o.register_timeout_s)
        t0 = self.clock()
        if known is not None and reg["scenario"] == known[0]:
            self.scenario, suite = known[1], known[2]
        else:
            try:
                self.scenario = parse_scenario(yaml.safe_load(reg["scenario"]), "scenario from the scheduler")
            except Exception as exc:   # ScenarioError, yaml.YAMLError, or a YAML document that is not a map
                raise AgentError(f"bad scenario from the scheduler: {exc}") from None
            suite = None
        if self.me not in range(1, self.scenario.n_uavs + 1):
            raise AgentError(f"UAV id {self.me} is not in this run (1..{self.scenario.n_uavs})")
        suite = self.suite = suite or SensorSuite(self.scenario)
        own = suite.own(self.me, 0)
        self.node = make_node(self.scenario, suite, own)
        poses = suite.world.poses(0)
        self.link = LinkModel(self.scenario.network, self.scenario.seed, {i: p.t for i, p in poses.items()})
        self._listen(self._radio_sources(suite))
        self.trace.write("ready", uav=self.me, setup_s=self.clock() - t0, ranges=len(own.ranges),
                         detections=len(own.detections), features=len(own.features) if own.features else 0)
        self._query("ready", self.o.register_timeout_s)

    def _radio_sources(self, suite: SensorSuite) -> frozenset[int] | None:
        """The UAVs whose radio messages can reach this one: those within the link model's range of
        it in some period of the run (every period's positions follow from the seeded world, so
        they are known before the first phase); None when that is every other UAV.

        Subscribing here, before ``ready``, is what makes it safe: the declarations leave this
        session ahead of the ``ready`` query, and no radio message is sent before the scheduler
        has every UAV's ``ready``."""
        s = self.scenario
        assert s is not None and self.link is not None
        others = [j for j in suite.world.ids if j != self.me]
        srcs: set[int] = set()
        for p in range(online_periods(s)):
            link = self.link if p == 0 else self._link_at(p)
            srcs.update(j for j in others if link.in_range(j, self.me))
        return None if len(srcs) == len(others) else frozenset(srcs)

    def _link_at(self, period: int) -> LinkModel:
        """The link model at the positions of ``period``."""
        s = self.scenario
        assert s is not None and self.suite is not None
        return LinkModel(s.network, s.seed, {i: p.t for i, p in self.suite.world.poses(period).items()})

    def _listen(self, sources: frozenset[int] | None) -> None:
        """Subscribe to the radio keys of ``sources`` (None: the whole radio plane); a UAV in range
        of every other listens to the whole plane, one subscription instead of one per UAV."""
        if sources is None:
            self.bus.subscribe(self.keys.radio_all, wake=False)
        else:
            for j in sorted(sources):
                self.bus.subscribe(self.keys.radio_from(j), wake=False)
        self.sources = sources

    def awaiting_radio(self) -> bool:
        """Does the agent wait for radio messages now: has the phase's ``close`` come and the phase
        not finished? Until the close, a radio message is only stored (:meth:`_store`), so the
        process's loop need not wake for it (its subscriptions are ``wake=False``): it is handled,
        in its place in arrival order, when the next control event wakes the loop, which leaves
        every state, packet and drop as they were."""
        return self.cur is not None and self.cur.close is not None

    def _hears(self, src: int) -> bool:
        """Does this agent receive ``src``'s radio messages (is it subscribed to its keys)?"""
        return self.sources is None or src in self.sources

    # --------------------------------------------------------------------- events
    def handle(self, ev: Event) -> int | None:
        """One event, then whatever it completed; the exit code once the agent is done."""
        rc = self._dispatch(ev)
        return rc if rc is not None else self.poll()

    def poll(self) -> int | None:
        """Between events: finish a phase whose messages are all in (or whose wait ran out); exit
        (:data:`EXIT_FAILURE`) once the scheduler has been gone for ``sched_lost_s``."""
        self._try_finish_phase()
        if self.sched_gone_since is not None and self.clock() - self.sched_gone_since > self.o.sched_lost_s:
            self.rec.exit("scheduler gone")
            return EXIT_FAILURE
        return None

    def _dispatch(self, ev: Event) -> int | None:
        """One event; nothing a peer sends ends the agent: a malformed message is counted by cause
        and dropped, and a handler's unexpected exception is logged, counted and survived."""
        try:
            return self._dispatch_one(ev)
        except (AgentError, TraceError):    # a full disk is a fault of this host, not a malformed packet
            raise
        except Exception as exc:   # the boundary: a bug a packet can reach must not end the agent
            log.exception("handling %s on %s", ev.kind, ev.key)
            self._ctrl_drop("internal_error", f"{type(exc).__name__}: {exc}", len(ev.payload or b""),
                            key=str(ev.key)[:200])
            return None

    def _ctrl_drop(self, cause: str, detail: object, n_bytes: int, **extra) -> None:
        """A control message (or other non-radio event) dropped: counted and traced as a ``drop``."""
        self.drops[cause] += 1
        self.rec.drop(cause, n_bytes=n_bytes, detail=detail, **extra)

    def _dispatch_one(self, ev: Event) -> int | None:
        if ev.kind == "alive":
            self._on_alive(ev)
            return None
        if ev.key == self.keys.sched_cmd or ev.key == self._grant_key:
            return self._on_cmd(ev)
        self._on_radio(ev)
        return None

    def _on_alive(self, ev: Event) -> None:
        if ev.alive:
            self.sched_alive, self.sched_gone_since = True, None
        else:
            self.sched_alive = False
            self.sched_gone_since = self.clock()
            self.trace.write("sched_lost", uav=self.me)

    # --------------------------------------------------------------- scheduler
    def _on_cmd(self, ev: Event) -> int | None:
        try:
            op, val = memo(ev, "cmd", lambda b: ctrl.sched_cmd_from(ctrl.unpack(b)), ctrl.CtrlError)
        except ctrl.CtrlError as exc:
            self._ctrl_drop("ctrl_malformed", exc, len(ev.payload))
            return None
        self.ctrl_rx[op] += 1
        idx = val[0].index if op == "phase" else val[0] if op in ("grant", "close") else None
        self.rec.ctrl("rx", op, len(ev.payload), idx)
        try:
            if op == "phase":
                self._on_phase(*val)
            elif op == "grant":
                self._on_grant(*val)
            elif op == "close":
                self._on_close(*val)
            elif op == "drop" and val[0] == self.me:
                self.rec.exit("dropped by the scheduler")
                return EXIT_DROPPED
            elif op == "drop":
                self.dropped.add(val[0])
            elif op == "stop":
                self._finish(val)
                return EXIT_OK
        except _Refused as exc:
            self._ctrl_drop(exc.cause, f"{op}: {exc}", len(ev.payload), phase=idx)
        return None

    def _on_phase(self, phase: Phase, vms: float) -> None:
        if phase.index <= self.last_phase:
            raise _Refused("ctrl_old_phase", f"phase {phase.index} again (at {self.last_phase})")
        if phase.index > self.last_phase + PHASE_WINDOW:
            raise _Refused("ctrl_phase_jump", f"phase {phase.index} jumps from {self.last_phase}")
        assert self.node is not None
        self.cur = st = _PhaseState(phase, vms)
        self.last_phase = phase.index
        if phase.kind == PhaseKind.PERIOD:
            self._next_period()
        msg = self.node.begin_phase(phase)
        if msg is not None:
            self.seq += 1
            st.pending = encode(Envelope(msg, self.seq, phase.index, phase.slots.get(self.me, 0), int(vms * 1e6),
                                self._ns()))
            st.sent_seq = self.seq
            st.pending_kind = msg.kind
            self.node.note_sent(len(st.pending))
        if self.me in phase.active:   # the scheduler waits for the active nodes only
            self._send_ctrl("begun", "begun", i=phase.index, send=st.pending is not None,
                            bytes=len(st.pending) if st.pending else 0, seq=st.sent_seq)
        for ev, env in self.future.pop(phase.index, []):
            self._store(ev, env)
        for k in [k for k in self.future if k < phase.index]:
            for ev, env in self.future.pop(k):
                self._drop(ev, env, "stale")

    def _on_grant(self, i: int, slot: int) -> None:
        st = self.cur
        if st is None or i != st.phase.index:
            raise _Refused("ctrl_other_phase", "grant for another phase")
        if st.pending is None or slot != st.phase.slots.get(self.me, 0):
            return
        data, st.pending = st.pending, None
        self.bus.put(self.keys.radio(self.me, st.pending_kind), data)
        self.rec.sent(st.pending_kind, st.sent_seq, st.phase.index, st.phase.slots.get(self.me, 0), len(data), st.vms)

    def _on_close(self, i: int, sent: dict[int, int], coll: set[tuple[int, int]]) -> None:
        st = self.cur
        if st is None or i != st.phase.index:
            raise _Refused("ctrl_other_phase", "close for another phase")
        if st.close is not None:
            raise _Refused("ctrl_duplicate", "second close for this phase")
        st.close = {"sent": sent, "coll": coll}
        st.close_deadline_s = self.clock() + self.o.missing_wait_s

    # ------------------------------------------------------------------- radio
    def _on_radio(self, ev: Event) -> None:
        parsed = self.keys.parse_radio(ev.key)
        if parsed is None:
            self.drops["foreign_key"] += 1
            self.rec.drop("foreign_key", key=ev.key, n_bytes=len(ev.payload))
            return
        src, kind = parsed
        if src == self.me:
            return       # our own transmission, delivered back by the local session
        if self.scenario is not None and not 1 <= src <= self.scenario.n_uavs:
            self.drops["unknown_src"] += 1
            self.rec.drop("unknown_src", key=ev.key, n_bytes=len(ev.payload))
            return
        try:
            env = decoded(ev)
        except CodecError as exc:
            self.drops["malformed"] += 1
            self.rec.drop("malformed", src=src, kind=kind, detail=exc, n_bytes=len(ev.payload))
            return
        if env.src != src or env.kind != kind:
            self._drop(ev, env, "spoofed")
            return
        if self.cur is None or env.phase > self.cur.phase.index:
            if env.phase <= self.last_phase + 1 and env.phase > 0:
                early = self.future.setdefault(env.phase, [])      # phase announcement still on its way
                if sum(1 for _, e in early if e.src == src) >= MAX_COPIES:
                    self._drop(ev, env, "flood")
                else:
                    early.append((ev, env))
            else:
                self._drop(ev, env, "bad_phase")
            return
        if env.phase < self.cur.phase.index:
            self._drop(ev, env, "stale")
            return
        self._store(ev, env)

    def _store(self, ev: Event, env: Header) -> None:
        assert self.cur is not None
        lst = self.cur.rx.setdefault(env.src, [])
        same = [r for r in lst if r.env.seq == env.seq]
        if same:
            # keep the first copy: a byte-identical repeat is a duplicate (replay), anything else with
            # the same seq a conflicting copy (the scheduler judges the collision)
            self._drop(ev, env, "duplicate" if any(r.payload == ev.payload for r in same) else "conflicting_copy")
            return
        if len(lst) >= MAX_COPIES:
            self._drop(ev, env, "flood")
            return
        lst.append(_Rx(env, len(ev.payload), ev.rx_wall_ns, ev.payload, ev))

    def _drop(self, ev: Event | None, env: Header, cause: str, n_bytes: int | None = None, **extra) -> None:
        self.drops[cause] += 1
        self.rec.drop(cause, src=env.src, kind=env.kind, seq=env.seq, phase=env.phase, **extra,
                      n_bytes=n_bytes if n_bytes is not None else (len(ev.payload) if ev else 0))

    # -------------------------------------------------------------- end of phase
    def _try_finish_phase(self) -> None:
        st = self.cur
        if st is None or st.close is None:
            return
        sent = st.close["sent"]
        assert self.link is not None
        # the run's UAVs it does not listen to (an id outside the run is waited for like any message
        # not here: there is no position to judge it by)
        unheard = {s for s in sent if s != self.me and not self._hears(s) and s in self.link.positions}
        missing = [s for s, q in sent.items() if s != self.me and s not in unheard
                   and not any(r.env.seq == q for r in st.rx.get(s, []))]
        if missing and self._owed(st, missing):
            return
        assert self.node is not None
        inbox = []
        for src in sorted(st.rx.keys() | unheard):     # by sender, as every message had been received
            if src in unheard:
                self._unheard(st, src)
                continue
            for r in st.rx[src]:
                inbox_msg = self._judge(st, r)
                if inbox_msg is not None:
                    inbox.append(inbox_msg)
        for s in missing:
            self.drops["transport"] += 1
            self.rec.drop("transport", src=s, seq=sent[s], phase=st.phase.index)
        report = self.node.end_phase(st.phase, inbox)
        n = self.node
        if st.phase.kind in LTI_KINDS:
            self.lti_pose = n.pose         # where LTI left it: the run's LTI state of this UAV
        fields = {"phase": st.phase.index, "kind": st.phase.kind, "active": self.me in st.phase.active,
                  "iteration": report.iteration, "cost": report.cost, "begin_ms": report.begin_s * 1e3,
                  "cpu_ms": report.cpu_s * 1e3, "end_ms": report.end_s * 1e3, "stopped": report.stopped,
                  "layer": report.layer, "initialised": report.initialised, "vms": st.vms}
        if n.pose is not None and (fields["active"] or st.phase.kind == "lti"):
            # the states a phase changed: an active node's, and every node's after an LTI phase
            self.rec.state(fields, n.pose.to_dict())
        self._send_ctrl("report", "report", i=st.phase.index, **ctrl.report_fields(report))
        self.cur = None

    def _owed(self, st: _PhaseState, missing: list[int]) -> bool:
        """Must the phase still wait for the ``missing`` radio messages (the scheduler heard them)?

        The router that delivered them to the scheduler delivers them here too, however late the
        load makes it, and giving one up would change this UAV's state (``uavrel sim`` always has
        it). So a message from a UAV the schedule still holds is waited for without a limit; the
        liveness rules are elsewhere: the scheduler drops a receiver silent past its phase timeout
        (this agent then exits on its ``drop``), and the agent exits once the scheduler is gone
        (:meth:`poll`). Only a UAV the scheduler has dropped (died, or silent) owes nothing for
        sure: its message is waited for ``missing_wait_s`` after the close, then traced as a
        ``transport`` drop."""
        if any(s not in self.dropped for s in missing):
            return True
        return self.clock() < st.close_deadline_s

    def _unheard(self, st: _PhaseState, src: int) -> None:
        """The close lists a message from ``src``, a UAV this agent does not listen to: out of its
        range in this period (:meth:`_radio_sources`), so traced as the ``out_of_range`` drop the
        link model would make of it (or a ``collision``, which is judged first, :meth:`_judge`),
        with what the close tells of it: sender, sequence number, phase."""
        assert st.close is not None and self.link is not None
        seq = st.close["sent"][src]
        cause = "collision" if (src, seq) in st.close["coll"] else OUT_OF_RANGE
        if cause == OUT_OF_RANGE and self.link.in_range(src, self.me):
            raise AgentError(f"UAV {src} is in range of UAV {self.me} in phase {st.phase.index} but not listened to")
        self.drops[cause] += 1
        self.rec.drop(cause, src=src, seq=seq, phase=st.phase.index)

    def _judge(self, st: _PhaseState, r: _Rx):
        """Collision check against the scheduler's record, then the link model."""
        env, src = r.env, r.env.src
        assert st.close is not None and self.link is not None
        if (src, env.seq) in st.close["coll"] or st.close["sent"].get(src) != env.seq \
                or env.slot != st.phase.slots.get(src, -1):
            self._drop(None, env, "collision", r.n_bytes)
            return None
        d = self.link.deliver(src, self.me, st.phase.index, r.n_bytes)
        if not d.delivered:
            self._drop(None, env, d.cause or "link", r.n_bytes)
            return None
        try:
            msg = message_of(r)
        except CodecError as exc:   # a well-formed header around a body that is not: counted, dropped
            self._drop(None, env, "malformed", r.n_bytes, detail=exc)
            return None
        self.rec.recv(src, env.kind, env.seq, env.phase, r.n_bytes, d.delay_ms, env.tv_ns / 1e6 + d.delay_ms,
                      (r.rx_wall_ns - env.tw_ns) / 1e6)
        self.heard += 1
        return msg

    def _next_period(self) -> None:
        """A ``period`` phase: the world has moved. Record how this period ended, measure again,
        build the new period's estimator and start it from the carried estimate (schemes/online.py),
        and move the link model to the new positions."""
        assert self.node is not None and self.scenario is not None and self.suite is not None
        n, s = self.node, self.scenario
        # its local graph's edges by type, as ``final`` has them: Fig. 13d counts them per period
        self.trace.write("period_end", uav=self.me, period=self.period, **self._end_fields(n),
                         edges=node_edges(n))
        own = self.suite.own(self.me, self.period + 1)
        carry = n.carry(self.heard, s.motion.predict, self.history, own.odometry, s.motion.carry)
        self.period += 1
        self.heard = 0
        self.node = make_node(s, self.suite, own, period=self.period)
        if carry is not None:
            self.node.resume(carry, reanchor=s.motion.carry == "reanchor")
        self.link = self._link_at(self.period)
        if self.sources is not None:
            # _radio_sources covered the run's planned periods; a scheduler announcing one more
            # finds this agent listening to its new neighbours too, before ``begun`` goes out
            new = {j for j in self.suite.world.ids if j != self.me and j not in self.sources
                   and self.link.in_range(j, self.me)}
            for j in sorted(new):
                self.bus.subscribe(self.keys.radio_from(j), wake=False)
            self.sources |= new

    def _end_fields(self, n: Node) -> dict:
        """How this UAV's estimator ended (a period, or the run): the fields of ``period_end`` and
        ``final`` records (``heard``: radio messages delivered to it in the period)."""
        max_rounds = self.scenario.estimation.max_rounds if self.scenario else 0
        out = {"pose": n.pose.to_dict() if n.pose is not None else None,
               "lti_pose": self.lti_pose.to_dict() if self.lti_pose is not None else None,
               "iteration": n.iteration, "layer": n.layer, "init_method": n.init_method,
               "stop_reason": stop_reason(n, max_rounds), "heard": self.heard}
        ratio = n.baseline.step_ratio if n.baseline is not None else None
        if ratio is not None:               # ASAPP's step above its bound here (summary: asapp_step_over_bound)
            out["asapp_step_ratio"] = ratio
        return out

    def _finish(self, reason: str | None) -> None:
        n = self.node
        assert n is not None
        n.close_lti()       # every local graph is built before the final states are read
        edges = node_edges(n)
        end = self._end_fields(n)
        reason = end["stop_reason"]
        self.trace.write("final", uav=self.me, **end, edges=edges, drops=dict(self.drops),
                         ctrl_rx=dict(self.ctrl_rx), ctrl_tx=dict(self.ctrl_tx), period=self.period,
                         overflow=self.bus.overflow, stop=reason,
                         sync=n.sync.decisions if n.sync is not None else [],
                         peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)

    def close(self) -> None:
        self.trace.close()


def decoded(ev: Event) -> Header:
    """The radio envelope's header of ``ev`` (raises :class:`CodecError`), decoded once per event."""
    return memo(ev, "env", decode_header, CodecError)


def message_of(r: _Rx) -> object:
    """The message of a radio envelope the link model delivered (raises :class:`CodecError`), its
    body decoded once per event: the in-memory hub hands one event to every receiver."""
    if r.ev is None:
        return decode_message(r.env)
    return memo(r.ev, "msg", lambda _payload: decode_message(r.env), CodecError)
