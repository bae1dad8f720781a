"""The scheduler's side of the phase protocol, over any :class:`~uavrel.net.bus.Bus`.

The scheduler is the synchronised clock and the TDMA MAC of the emulated radio. It runs the
:class:`~uavrel.schemes.schedule.Planner`:

1. waits until every UAV has registered (it answers with the resolved scenario) and
   reported ready;
2. per phase: announces it (index, kind, active nodes, TDMA slots from the two-hop
   colouring, virtual start time); waits for every active node's ``begun``; grants the
   slots that have a transmitter one after the other (a grant to each of the slot's
   senders on its own key), each until the scheduler itself
   has heard that slot's radio messages (a radio message heard while its sender's slot
   is not open is a collision that no receiver gets); sends ``close`` (who transmitted,
   which were collisions); waits for every node's report; advances the virtual clock;
3. stops the run when the planner has no next phase (every node converged or hit the
   round limit).

A UAV whose liveliness token disappears, or that stays silent past the phase timeout,
is reported, dropped from the schedule (:meth:`Planner.drop`) and the others go on.

The class knows no transport or process: ``python -m agents.scheduler`` runs it as the Zenoh
router of a swarm, ``uavrel sim`` over the in-memory bus (:mod:`uavrel.runtime.memory`).
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections import Counter
from collections.abc import Callable

from uavrel.clock import wall_time_s
from uavrel.net import auth, ctrl
from uavrel.net.bus import Bus, Event
from uavrel.net.codec import CodecError, peek
from uavrel.net.keys import Keys
from uavrel.runtime.events import SchedulerEvents
from uavrel.runtime.lifecycle import EXIT_OK
from uavrel.runtime.tracing import Trace
from uavrel.scenario import Scenario, scenario_to_yaml
from uavrel.schemes.assembly import make_planner
from uavrel.schemes.schedule import LTI_KINDS, Phase, PhaseKind, PhaseReport
from uavrel.trace import TraceError
from uavrel.world.truth import World

log = logging.getLogger("uavrel.runtime.scheduler")


class SchedulerError(RuntimeError):
    """The run cannot go on; one line for the user."""


class Scheduler:
    """Registration, phases, slot grants, liveliness, stop."""

    def __init__(self, scenario: Scenario, keys: Keys, bus: Bus, trace: Trace,
                 register_timeout_s: float = 120.0, phase_timeout_s: float = 60.0, drain_timeout_s: float = 10.0,
                 clock: Callable[[], float] = wall_time_s, check: Callable[[], None] = lambda: None,
                 world: World | None = None, lti_only: bool = False) -> None:
        """``clock``: seconds (wall time, or the in-memory hub's clock); ``check``: called while
        waiting, raises :class:`SchedulerError` to give up (a signal, the launcher gone);
        ``world``: the scenario's world if already built; ``lti_only``: stop once LTI is over
        (the centralized baseline solves the rest itself)."""
        self.s = scenario
        self.keys = keys
        self.bus = bus
        self.trace = trace
        self.rec = SchedulerEvents(trace)
        self.register_timeout_s = register_timeout_s
        self.phase_timeout_s = phase_timeout_s
        self.drain_timeout_s = drain_timeout_s
        self.clock = clock
        self.check = check
        self.lti_only = lti_only
        world = self.world = world or World(scenario)
        self.ids = world.ids
        self.comm = world.comm_neighbours(0)
        self.planner = make_planner(scenario, self.ids, self.comm)
        self.scenario_yaml = scenario_to_yaml(scenario)
        self.registered: dict[int, dict] = {}
        self.ready: set[int] = set()
        self.alive: set[int] = set()
        self.dead: set[int] = set()
        self.counts: Counter[str] = Counter()
        self._told: set[tuple[int, int | None]] = set()   # (dropped UAV, phase) told again
        # per-phase state
        self.phase: Phase | None = None
        self.begun: dict[int, ctrl.Begun] = {}
        self.reports: dict[int, PhaseReport] = {}
        self.open_slot: int | None = None
        self.heard: dict[int, int] = {}
        self.coll: list[tuple[int, int]] = []
        self.seen: set[bytes] = set()      # digests of the radio envelopes heard in this phase
        #: the scheduler's credentials (UAV keys: proof of registration); None only in unit tests
        self.creds: auth.Credentials | None = None
        self._nonces: set[bytes] = set()

    # ------------------------------------------------------------------ plumbing
    def declare(self) -> None:
        k = self.keys
        self.bus.subscribe(k.uav_ctrl_all)
        self.bus.subscribe(k.radio_all)
        self.bus.subscribe_liveliness(k.alive_all)
        self.bus.declare_queryable(k.sched_register)
        self.bus.declare_token(k.alive("sched"))

    def _cmd(self, op: str, **fields) -> None:
        data = ctrl.pack(op, **fields)
        self.bus.put(self.keys.sched_cmd, data)
        self.counts[f"tx_{op}"] += 1
        self.counts["tx_bytes"] += len(data)

    def _grant(self, uavs: list[int], i: int, slot: int) -> None:
        """Open ``slot`` of phase ``i``: one grant to each of its senders on its own key. The other
        UAVs have nothing to do in the slot, so they are not woken for it (in a swarm every grant
        on the shared command key cost every UAV process a wake-up per slot)."""
        data = ctrl.pack("grant", i=i, slot=slot)
        for u in sorted(uavs):
            self.bus.put(self.keys.sched_grant(u), data)
            self.counts["tx_grant"] += 1
            self.counts["tx_bytes"] += len(data)

    def _wait(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Handle events until ``done()`` or the timeout; False on timeout."""
        deadline = self.clock() + timeout_s
        while not done():
            self.check()
            left = deadline - self.clock()
            if left <= 0:
                return False
            ev = self.bus.recv(min(left, 0.05))
            if ev is not None:
                self._dispatch(ev)
        return True

    def _dispatch(self, ev: Event) -> None:
        """One event; nothing a peer sends ends the scheduler: a malformed message is counted by
        cause and dropped, and a handler's unexpected exception is logged, counted and survived."""
        try:
            self._dispatch_one(ev)
        except (SchedulerError, TraceError):    # a full disk is a fault of this host, not a malformed packet
            raise
        except Exception as exc:   # the boundary: a bug a packet can reach must not end the run
            log.exception("handling %s on %s", ev.kind, ev.key)
            self._malformed("internal_error", ev, f"{type(exc).__name__}: {exc}")

    def _malformed(self, cause: str, ev: Event, detail: object) -> None:
        self.counts[cause] += 1
        self.rec.drop(cause, ev.key, len(ev.payload or b""), detail)

    def _dispatch_one(self, ev: Event) -> None:
        if ev.kind == "alive":
            self._on_alive(ev)
        elif ev.kind == "query":
            self._on_query(ev)
        elif self.keys.parse_uav_ctrl(ev.key) is not None:
            self._on_uav_ctrl(ev)
        elif self.keys.parse_radio(ev.key) is not None:
            self._on_radio(ev)
        else:
            self.counts["foreign"] += 1

    # ------------------------------------------------------------- registration
    def _proof_error(self, m: dict, uav: int, op: str, pid: int | None) -> str | None:
        """Why a register / ready request for ``uav`` is not UAV ``uav``'s own (None: it is):
        it must carry auth.register_proof made with UAV ``uav``'s key, and a fresh nonce."""
        if self.creds is None:
            return None
        nonce = m.get("nonce")
        why = auth.check_register(self.creds, uav, op, pid, nonce, m.get("proof"))
        if why is None and nonce in self._nonces:
            why = "replayed request"
        if why is None:
            self._nonces.add(nonce)
        return why

    def _on_query(self, ev: Event) -> None:
        try:
            m = ctrl.unpack(ev.payload)
            q = ctrl.query_from(m)
        except ctrl.CtrlError as exc:
            self._malformed("bad_query", ev, exc)
            self.bus.reply(ev, self.keys.sched_register, ctrl.pack("error", ok=False, error="malformed request"))
            return
        op, uav = q.op, q.uav
        self.counts[f"rx_{op}"] += 1
        why = self._proof_error(m, uav, op, q.pid) if uav in self.ids else None
        if uav not in self.ids:
            rep = ctrl.pack(op, ok=False, error=f"UAV id {uav} is not in this run (1..{len(self.ids)})")
        elif why is not None:
            self.counts["bad_proof"] += 1
            self.trace.write("refused", uav=uav, op=op, why=why)
            rep = ctrl.pack(op, ok=False, error=f"refused: {why}")
        elif op == "register":
            prev = self.registered.get(uav)
            if prev is not None and prev.get("pid") != q.pid and uav in self.alive:
                rep = ctrl.pack(op, ok=False, error=f"UAV {uav} is already registered (pid {prev.get('pid')})")
            else:
                self.registered[uav] = {"pid": q.pid, "host": q.host}
                self.trace.write("register", uav=uav, pid=q.pid, host=q.host)
                rep = ctrl.pack(op, ok=True, scenario=self.scenario_yaml, n=len(self.ids))
        elif op == "ready":
            self.ready.add(uav)
            self.trace.write("agent_ready", uav=uav)
            rep = ctrl.pack(op, ok=True)
        else:
            rep = ctrl.pack(op, ok=False, error=f"unknown request {op!r}")
        self.bus.reply(ev, self.keys.sched_register, rep)

    def _on_alive(self, ev: Event) -> None:
        who = self.keys.parse_alive(ev.key)
        if who is None or not who.isdigit():
            return
        uav = int(who)
        if ev.alive:
            self.alive.add(uav)
            if uav in self.dead:
                self._tell_dropped(uav)     # back after its drop (frozen past its lease): tell it
            return
        self.alive.discard(uav)
        if uav in self.ready and uav not in self.dead and self.phase is not None:
            self._drop(uav, "died")

    def _tell_dropped(self, uav: int) -> None:
        """Repeat ``drop`` to a dropped UAV that is heard again (once per phase): it missed the first
        one (frozen, its session gone), and it must exit rather than follow the run as a ghost."""
        key = (uav, self.phase.index if self.phase else None)
        if key in self._told:
            return
        self._told.add(key)
        self.trace.write("ghost", uav=uav, phase=key[1])
        self._cmd("drop", uav=uav, cause="dropped earlier")

    def _drop(self, uav: int, cause: str) -> None:
        self.dead.add(uav)
        self.planner.drop(uav)
        self.rec.dead(uav, cause, self.phase.index if self.phase else None)
        log.warning("UAV %d %s; dropped from the schedule", uav, cause)
        self._cmd("drop", uav=uav, cause=cause)

    # -------------------------------------------------------------------- phases
    def _on_uav_ctrl(self, ev: Event) -> None:
        uav, what = self.keys.parse_uav_ctrl(ev.key) or (0, "")
        self.counts["rx_bytes"] += len(ev.payload)
        try:
            sender, idx, body = ctrl.uav_msg_from(ctrl.unpack(ev.payload), what)
        except ctrl.CtrlError as exc:
            self._malformed("bad_ctrl", ev, exc)
            return
        self.counts[f"rx_{what}"] += 1
        if uav in self.dead and sender == uav:
            self.counts["late_ctrl"] += 1
            self._tell_dropped(uav)
            return
        if self.phase is None or idx != self.phase.index or sender != uav:
            self.counts["late_ctrl"] += 1
            return
        if what == "begun":
            self.begun[uav] = body
        else:
            self.reports[uav] = body

    def _on_radio(self, ev: Event) -> None:
        """MAC timing: a radio message counts only if heard while its sender's slot is open."""
        src, _kind = self.keys.parse_radio(ev.key) or (0, "")
        try:
            claimed, seq, idx = peek(ev.payload)
        except CodecError as exc:   # garbage on the radio plane: the agents count it too
            self._malformed("radio_malformed", ev, exc)
            return
        if claimed != src:
            # an envelope that claims another sender than its key: every receiver drops it as
            # spoofed, so it must not mark the real sender's message as a collision either
            self._malformed("radio_spoofed", ev, f"src {claimed} on the key of {src}")
            return
        ph = self.phase
        digest = hashlib.sha256(ev.payload).digest()
        if ph is not None and idx == ph.index:
            if digest in self.seen:
                # a byte-identical repeat (replay) of an envelope already heard in this phase: not a
                # second transmission, so no collision; receivers keep their first copy
                self.counts["radio_duplicate"] += 1
                self.rec.duplicate(src, seq, idx)
                return
            self.seen.add(digest)
        begun = self.begun.get(src)
        expected = (ph is not None and idx == ph.index and self.open_slot is not None
                    and ph.slots.get(src) == self.open_slot and begun is not None and begun.send
                    and src not in self.heard)
        if expected:
            self.heard[src] = seq
        else:
            if ph is not None and idx == ph.index and src in ph.slots and len(self.coll) < ctrl.MAX_ITEMS:
                self.coll.append((src, seq))      # only this phase's collisions matter to receivers
            self.counts["collisions"] += 1
            self.rec.collision(src, seq, idx, self.open_slot)

    def _live(self, ids) -> list[int]:
        return [i for i in ids if i not in self.dead]

    def _all_in(self, ids: list[int], have) -> bool:
        """Is every UAV of ``ids`` in ``have`` or dead? (A count first: this runs after every event.)"""
        return len(have) + len(self.dead) >= len(ids) and all(i in have or i in self.dead for i in ids)

    def _await_all(self, what: str, ids: list[int], have: dict) -> None:
        ok = self._wait(lambda: self._all_in(ids, have), self.phase_timeout_s)
        if not ok:
            for i in ids:
                if i not in have and i not in self.dead:
                    self._drop(i, f"silent ({what} timeout)")

    def run_phase(self, phase: Phase) -> None:
        self.phase, self.begun, self.reports, self.heard, self.coll, self.seen = phase, {}, {}, {}, [], set()
        vms = self.planner.virtual_ms
        t0 = self.clock()
        if phase.kind == PhaseKind.PERIOD:
            # the world has moved: the new period's radio graph for TDMA (the agents' link models
            # move with it, runtime/agent.py)
            self.comm = self.world.comm_neighbours(self.planner.period)
            self.planner.set_comm(self.comm)
            self.trace.write("period", period=self.planner.period, phase=phase.index, virtual_ms=vms)
        self._cmd("phase", **ctrl.phase_fields(phase, vms))
        self._await_all("begun", self._live(phase.active), self.begun)
        senders = {i for i, b in self.begun.items() if b.send and i not in self.dead}
        for slot in range(phase.n_slots):
            members = [i for i in senders if phase.slots.get(i) == slot]
            if not members:
                continue
            self.open_slot = slot
            self._grant(members, phase.index, slot)
            ok = self._wait(lambda: self._all_in(members, self.heard), self.phase_timeout_s)
            if not ok:
                for i in members:
                    if i not in self.heard and i not in self.dead:
                        self._drop(i, "silent (no transmission in its slot)")
            self.open_slot = None
        self._cmd("close", i=phase.index, sent=dict(self.heard), coll=[list(c) for c in self.coll])
        self._await_all("report", self._live(self.ids), self.reports)
        reports = {i: r for i, r in self.reports.items() if i not in self.dead}
        dur = self.planner.on_reports(phase, reports)
        stopped = sum(1 for r in reports.values() if r.stopped)
        self.trace.write("phase", phase=phase.index, kind=phase.kind, active=list(phase.active), slots=phase.n_slots,
                         senders=sorted(self.heard), collisions=len(self.coll), duration_ms=dur,
                         virtual_ms=self.planner.virtual_ms, wall_ms=(self.clock() - t0) * 1e3,
                         running=len(self.planner.running()), stopped=stopped, alive=len(self._live(self.ids)),
                         round=max((r.iteration for r in reports.values()), default=0),
                         **self.planner.last_breakdown())

    # ----------------------------------------------------------------------- run
    def run(self) -> int:
        """The whole run: :meth:`begin`, every phase the planner gives, :meth:`end`."""
        self.begin()
        while (phase := self.planner.next_phase()) is not None:
            if self.lti_only and phase.kind not in LTI_KINDS:
                break
            self.run_phase(phase)
        return self.end()

    def begin(self) -> None:
        """Wait until every UAV has registered and reported ready."""
        self.trace.write("sched_start", run=self.keys.run, n=len(self.ids), scheme=self.planner.scheme,
                         pid=os.getpid(), zid=self.bus.zid())
        t0 = self.clock()
        if not self._wait(lambda: len(self.ready) == len(self.ids), self.register_timeout_s):
            missing = sorted(set(self.ids) - self.ready)
            raise SchedulerError(f"{len(missing)} UAV(s) never became ready: {missing[:20]}")
        self.trace.write("all_ready", n=len(self.ids), wait_s=self.clock() - t0)
        self._t_run = self.clock()

    def end(self) -> int:
        """Stop every agent, record the run's totals, wait for the agents to leave."""
        self.phase = None
        self.trace.write("converged_check", running=self.planner.running(), dead=sorted(self.dead))
        self._cmd("stop", reason="done")
        self.trace.write("stop", virtual_ms=self.planner.virtual_ms, lti_virtual_ms=self.planner.lti_virtual_ms,
                         phases=self.planner.phase_index, run_wall_s=self.clock() - self._t_run,
                         dead=sorted(self.dead), layers=self.planner.layers(), counts=dict(self.counts))
        self._wait(lambda: not (self.alive - self.dead), self.drain_timeout_s)
        self.trace.write("sched_end", lingering=sorted(self.alive - self.dead))
        return EXIT_OK
