"""The planner: which nodes are active in each phase, their TDMA slots, and the virtual clock.

The scheduler process of the swarm runs exactly this object; the in-process executor
runs it too, which is what makes the two executors agree. The planner's vocabulary is here as
well: the phase kinds (:class:`PhaseKind`), the :class:`Phase` it announces and the
:class:`PhaseReport` each node returns.

* LTI phases: every node that is initialised and has not yet sent its Init_cmd transmits.
  When none remains but some node still waits, an "lti_force" phase (no transmission) lets
  waiting nodes with a visual link take their best yaw; if that places nobody, an
  "lti_guess" phase lets the rest guess from ranges. When that changes nothing, a last
  "lti_graph" phase (no transmission) has every node build its local graph -- retry a guessed
  yaw, match its neighbours' features pairwise (PBM), compile the problem -- which the paper
  puts in the initialisation phase. Charged there, it costs every scheme the same; built
  lazily at a node's first iteration, it would be charged to parallel's first iteration phase
  while RIPPLE's and sequential's idle nodes built theirs uncharged.
* Iteration phases, by the scheme's registered order (:mod:`uavrel.schemes.orders`; DESIGN.md
  "TDMA and RIPPLE parity"): sequential -- one node at a time, by id; parallel -- every node;
  RIPPLE -- phase k activates the layers L <= k with L = k (mod 2): {1}, {2}, {1,3}, ...
  Stopped nodes are skipped; the run ends when every initialised node has stopped.
* Sync cycles (``sync=True``: the two-level correction and/or the global stopping rule,
  :mod:`uavrel.schemes.sync`): after every round (parallel: each phase; RIPPLE: each pair of
  phases; sequential: each pass over the running nodes) a ``coarse_up`` phase per layer,
  deepest first (that layer's initialised UAVs send to their parents), then a ``coarse_down``
  phase per layer from 1 to D-1 (that layer's UAVs with a deeper radio neighbour re-broadcast
  the root's decision).
* Periods (``motion.periods`` > 1): when a period's iterations end, a ``period`` phase (no radio,
  every live node active) moves the world on: each node measures again and carries its estimate
  over (:mod:`uavrel.schemes.online`); the planner runs the period's LTI afresh (every node sends
  one Init_cmd with its new measurements; carried nodes start from their prediction, only new or
  lost ones run LTI's placement); then the scheme iterates again.
* TDMA slots: a colouring of the transmitters in which none collide at a UAV that needs their
  message (net/tdma.py); in a plain run's iteration phases only the running UAVs need them.
* Virtual time of a phase = the slowest active node's compute + n_slots x slot length
  (air time of the largest message + guard) + one latency + the slowest receiver's processing.
  A slot whose owners all send nothing (event-triggered sending) still costs its full length
  (``network.idle_slots: hold``, a fixed schedule), or one guard time (``release``, carrier-sensed).
  Each phase record also carries what the paper's accounting (section V-C,
  :mod:`uavrel.schemes.paper_time`) needs: the largest degree and same-layer degree of the radio
  graph among the active nodes, the slot length and the latency charged.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum

from uavrel.net.link import air_time_ms
from uavrel.net.tdma import assign_slots
from uavrel.schemes import orders
from uavrel.scenario import NetworkConfig


class PhaseKind(StrEnum):
    """What a phase is for. The values are the strings the control plane and the traces carry."""

    LTI = "lti"                    # Init_cmds: the initialised nodes that have not sent theirs
    LTI_FORCE = "lti_force"        # no radio: waiting nodes with a visual link take their best yaw
    LTI_GUESS = "lti_guess"        # no radio: the rest guess, from ranges if need be
    LTI_FIX = "lti_fix"            # FrameFix broadcasts (estimation.lti_frames)
    LTI_GRAPH = "lti_graph"        # no radio: every node builds its local graph; closes LTI
    ITERATE = "iterate"            # local solves and StateRefresh_cmds, by the scheme's order
    COARSE_UP = "coarse_up"        # a sync cycle's convergecast, one layer (schemes/sync.py)
    COARSE_DOWN = "coarse_down"    # ... and its broadcast
    STAGE = "stage"                # no radio: every running node moves to its scheme's next stage (DGS, ASAPP)
    PERIOD = "period"              # no radio: the world has moved; every node measures again (schemes/online.py)


#: The initialisation phases: LTI proper, its forced and guessing rounds, the frame fixes, and the
#: local-graph build that closes it.
LTI_KINDS = (PhaseKind.LTI, PhaseKind.LTI_FORCE, PhaseKind.LTI_GUESS, PhaseKind.LTI_FIX, PhaseKind.LTI_GRAPH)
#: The phases of a sync cycle (the convergecast up the BFS tree, then the broadcast down).
SYNC_KINDS = (PhaseKind.COARSE_UP, PhaseKind.COARSE_DOWN)


@dataclass(frozen=True)
class Phase:
    """One phase of the run, as the planner (scheduler) announces it. ``kind`` is turned into a
    :class:`PhaseKind` (ValueError for any other string)."""

    index: int
    kind: PhaseKind
    active: tuple[int, ...]
    slots: dict[int, int] = field(default_factory=dict)   # transmitter -> TDMA slot

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", PhaseKind(self.kind))

    @property
    def n_slots(self) -> int:
        return (max(self.slots.values()) + 1) if self.slots else 0


@dataclass(frozen=True)
class PhaseReport:
    """What one node tells the planner at the end of a phase."""

    uav: int
    phase: int
    begin_s: float                 # compute time of the phase's computation (before transmitting)
    end_s: float                   # compute time spent absorbing the delivered messages
    sent_bytes: int                # size of the radio message it sent (0 if none)
    initialised: bool
    pending_init: bool             # initialised but Init_cmd not yet sent
    layer: int | None
    stopped: bool
    iteration: int
    cost: float | None
    cpu_s: float = 0.0             # measured thread CPU time of both parts, active nodes only (traced)
    pending_fix: bool = False      # knows a frame rotation it has not yet told (estimation.lti_frames)
    settled: bool = False          # a staged scheme's convergence flag, read by its order (DGS: change <= eta)


def slot_length_ms(max_bytes: int, net: NetworkConfig) -> float:
    """One TDMA slot: the air time of the phase's largest message plus the guard."""
    return air_time_ms(max_bytes, net.bitrate_bps) + net.guard_ms


def phase_air_ms(n_slots: int, max_bytes: int, n_sent: int, net: NetworkConfig,
                 busy_slots: int | None = None) -> float:
    """A phase's air time: its slots back to back, and the last message lands one latency later
    (nothing when no active node transmitted).

    ``busy_slots``: how many of the slots had a transmitter (None: all). With
    ``network.idle_slots: release`` an idle slot costs one guard time instead of a slot: the time
    its listeners need to find the channel empty before the next slot's owner starts. With
    ``hold`` (the fixed schedule) it costs a full slot, so event-triggered sending saves packets
    but no time."""
    if not n_sent:
        return 0.0
    slot = slot_length_ms(max_bytes, net)
    if net.idle_slots == "release" and busy_slots is not None:
        return busy_slots * slot + (n_slots - busy_slots) * net.guard_ms + net.latency_ms
    return n_slots * slot + net.latency_ms


def retime_ms(phases: list[dict], net: NetworkConfig, compute_factor: float = 1.0) -> float:
    """The virtual time ``phases`` (the planner's phase records, or a run's phase events) would
    have taken on another radio (``net``) and with compute ``compute_factor`` times as costly.

    Exact but for a few bytes, not an estimate: nothing in a run depends on the clock -- phases,
    TDMA slots, drops and stopping are decided per phase -- so bitrate, latency, guard and compute
    speed change only the time. The one exception is the envelope's virtual send time, a msgpack
    integer whose width (1 to 9 bytes) follows the clock, so a message of the rerun can be up to
    8 bytes longer or shorter (tests/schemes/test_schedule.py checks both against reruns). This is what lets one set
    of runs say where on the radio/compute plane one scheme overtakes another
    (tools/ripple_crossover.py).
    """
    return sum(compute_factor * (p["compute_ms"] + p["recv_ms"])
               + phase_air_ms(p["slots"], p["max_bytes"], p["n_sent"], net, p.get("busy_slots"))
               for p in phases)


def active_degrees(active: Iterable[int], comm: Mapping[int, set[int]],
                   layers: Mapping[int, int]) -> tuple[int, int]:
    """The radio graph among a phase's active nodes: its largest degree (the paper's Δ, section
    V-C, when the active nodes are all the running ones) and the largest number of same-layer
    neighbours (Δ_L). Traced with every phase, so that the paper's time accounting
    (:mod:`uavrel.schemes.paper_time`) needs nothing but a run's phase records."""
    act = set(active)
    nbrs = {i: set(comm.get(i, ())) & act for i in act}
    same = {i: sum(1 for j in nb if layers.get(i) is not None and layers.get(j) == layers.get(i))
            for i, nb in nbrs.items()}
    return max(map(len, nbrs.values()), default=0), max(same.values(), default=0)


class Planner:
    """Phase sequence, TDMA slots and virtual time for one run."""

    def __init__(self, scheme: str, ids: list[int], comm: Mapping[int, set[int]], net: NetworkConfig,
                 compute_scale: float = 1.0, max_rounds: int = 60, sync: bool = False,
                 context: Mapping[str, object] | None = None, periods: int = 1) -> None:
        self.order = orders.get(scheme)          # ValueError for a scheme nobody registered
        self.reports: dict[int, PhaseReport] = {}
        # what an order may read besides its arguments: the radio graph, the nodes' latest reports
        # (a live view) and the scheme's settings (``context``, from the scenario)
        self._order_state: dict = {"comm": comm, "reports": self.reports, **(context or {})}
        self.scheme = scheme
        self.ids = sorted(ids)
        self.comm = comm
        self.net = net
        self.compute_scale = compute_scale
        self.max_rounds = max_rounds
        self.phase_index = 0
        self.iter_phase = 0
        self.in_lti = True
        self._forced = 0
        self._graph_built = False
        self.virtual_ms = 0.0
        self.lti_virtual_ms = 0.0
        self.dead: set[int] = set()
        self.phases: list[dict] = []
        self.sync = sync
        self._sync_queue: list[tuple[PhaseKind, list[int]]] = []
        self._round_done = False
        self.sync_cycles = 0
        self.periods = periods
        self.period = 0

    # --------------------------------------------------------------- status
    def _alive(self) -> list[int]:
        return [i for i in self.ids if i not in self.dead]

    def layers(self) -> dict[int, int]:
        return {i: r.layer for i, r in self.reports.items() if r.layer is not None}

    def running(self) -> list[int]:
        """Initialised nodes that have not stopped."""
        return [i for i in self._alive() if i in self.reports and self.reports[i].initialised
                and not self.reports[i].stopped]

    def drop(self, uav: int) -> None:
        """A node died: it leaves the schedule; the others go on (in every later period too)."""
        self.dead.add(uav)

    def set_comm(self, comm: Mapping[int, set[int]]) -> None:
        """The radio graph of a new period (TDMA slots and the orders read it)."""
        self.comm = comm
        self._order_state["comm"] = comm

    def _next_period(self) -> Phase | None:
        """After a period's last iteration: the next period's ``period`` phase, or None at the end."""
        if self.period + 1 >= self.periods or not self._alive():
            return None
        self.period += 1
        self.in_lti, self._forced, self._graph_built = True, 0, False
        self.iter_phase, self._sync_queue, self._round_done = 0, [], False
        return self._make(PhaseKind.PERIOD, self._alive())

    # --------------------------------------------------------------- phases
    def next_phase(self) -> Phase | None:
        if self.in_lti:
            if not self.reports:
                active = [i for i in self._alive() if i == 1] or []
            else:
                active = [i for i in self._alive() if i in self.reports and self.reports[i].pending_init]
            if active:
                self._forced = 0
                return self._make(PhaseKind.LTI, active)
            fixers = [i for i in self._alive() if i in self.reports and self.reports[i].pending_fix]
            if fixers:      # frame rotations learnt after Init_cmds went out (estimation.lti_frames)
                return self._make(PhaseKind.LTI_FIX, fixers)
            stuck = [i for i in self._alive() if i in self.reports and not self.reports[i].initialised]
            if stuck and self._forced < 2:
                # Delayed initialisation found no more helpful message. First let waiting nodes
                # with a visual link take their best yaw ("lti_force"); only if that places
                # nobody, let the rest guess from ranges alone ("lti_guess").
                self._forced += 1
                return self._make(PhaseKind.LTI_FORCE if self._forced == 1 else PhaseKind.LTI_GUESS, [])
            if not self._graph_built:
                self._graph_built = True
                return self._make(PhaseKind.LTI_GRAPH, [i for i in self._alive() if i in self.reports])
            self.in_lti = False
        return self._next_iteration() or self._next_period()

    def _next_iteration(self) -> Phase | None:
        limit = 2 * self.max_rounds + max(self.layers().values(), default=1) + 2
        while True:
            running = self.running()
            if not running or self.iter_phase >= limit * self.order.phases_per_round(len(self.ids)):
                return None
            if self._sync_queue:
                kind, active = self._sync_queue.pop(0)
                return self._make(kind, active)
            if self._round_done:
                self._round_done = False
                self._sync_queue = self._sync_cycle()
                if self._sync_queue:
                    self.sync_cycles += 1
                    continue
            self.iter_phase += 1
            chosen = self.order.choose(self.iter_phase, running, self.layers(), self._order_state)
            if chosen is None:
                return None
            active, boundary = list(chosen[0]), bool(chosen[1])
            if len(chosen) > 2 and chosen[2] == PhaseKind.STAGE:   # a staged scheme moves on (no radio)
                return self._make(PhaseKind.STAGE, running)
            if active:
                self._round_done = self._round_done or (self.sync and boundary)
                # A StateRefresh matters only to UAVs still iterating: a collision at a stopped UAV
                # or at one that never iterates (LTI's guesses) loses nothing (net/tdma.py). Sync
                # runs keep every UAV a receiver (conservative; the coarse-correction figures of docs/ARCHITECTURE.md are measured so).
                return self._make(PhaseKind.ITERATE, active, None if self.sync else set(running))

    def _sync_cycle(self) -> list[tuple[PhaseKind, list[int]]]:
        """The phases of one convergecast + broadcast over the BFS tree (see the module doc)."""
        tree = {i: r.layer for i, r in self.reports.items()
                if i not in self.dead and r.initialised and r.layer is not None}
        depth = max(tree.values(), default=1)
        if depth < 2:
            return []
        out: list[tuple[PhaseKind, list[int]]] = []
        for L in range(depth, 1, -1):
            out.append((PhaseKind.COARSE_UP, sorted(i for i, l in tree.items() if l == L)))
        for L in range(1, depth):
            out.append((PhaseKind.COARSE_DOWN, sorted(i for i, l in tree.items() if l == L
                                          and any(tree.get(j, 0) > L for j in self.comm.get(i, ())))))
        return [(k, a) for k, a in out if a]

    def _make(self, kind: PhaseKind, active: list[int], receivers: set[int] | None = None) -> Phase:
        """The phase, with TDMA slots for its transmitters (``receivers``: see net/tdma.py)."""
        self.phase_index += 1
        # lti_graph and stage: no radio
        slots = {} if kind in (PhaseKind.LTI_GRAPH, PhaseKind.STAGE, PhaseKind.PERIOD) else assign_slots(active, self.comm, receivers)
        return Phase(self.phase_index, kind, tuple(active), slots)

    def last_breakdown(self) -> dict[str, float]:
        """Where the last recorded phase's virtual time went (traced with every phase: compute
        against air time decides the schemes' time orderings, tools/bench_orderings.py)."""
        p = self.phases[-1]
        return {k: p[k] for k in ("compute_ms", "air_ms", "recv_ms", "cpu_ms", "max_bytes", "n_sent", "busy_slots",
                                  "slot_ms", "latency_ms", "max_degree", "max_layer_degree")}

    def on_reports(self, phase: Phase, reports: Mapping[int, PhaseReport]) -> float:
        """Record the phase's reports; advance and return the phase's virtual duration (ms)."""
        for i, r in reports.items():
            self.reports[i] = r
        act = [reports[i] for i in phase.active if i in reports]
        compute_ms = max((r.begin_s for r in act), default=0.0) * 1e3 * self.compute_scale
        recv_ms = max((r.end_s for r in reports.values()), default=0.0) * 1e3 * self.compute_scale
        max_bytes = max((r.sent_bytes for r in act), default=0)
        n_sent = sum(1 for r in act if r.sent_bytes > 0)
        # the slots with at least one transmitter (spatial reuse: a slot is idle only if all its owners are)
        busy_slots = len({phase.slots[r.uav] for r in act if r.sent_bytes > 0 and r.uav in phase.slots})
        slot_ms = slot_length_ms(max_bytes, self.net)
        air_ms = phase_air_ms(phase.n_slots, max_bytes, n_sent, self.net, busy_slots)
        dur = compute_ms + air_ms + recv_ms
        # the slowest active node's measured CPU time, traced beside the charged compute time (the two
        # are the same clock under time.compute=measured; uavrel/workmeter.py)
        cpu_ms = max((r.cpu_s for r in act), default=0.0) * 1e3
        self.virtual_ms += dur
        if phase.kind in LTI_KINDS or phase.kind == PhaseKind.PERIOD:
            self.lti_virtual_ms += dur      # initialisation time, summed over every period's LTI
        max_degree, max_layer_degree = active_degrees(phase.active, self.comm, self.layers())
        self.phases.append({"phase": phase.index, "kind": phase.kind, "active": len(phase.active),
                            "slots": phase.n_slots, "busy_slots": busy_slots, "slot_ms": slot_ms,
                            "max_bytes": max_bytes,
                            "n_sent": n_sent, "duration_ms": dur,
                            "virtual_ms": self.virtual_ms, "compute_ms": compute_ms, "air_ms": air_ms,
                            "recv_ms": recv_ms, "cpu_ms": cpu_ms, "max_degree": max_degree,
                            "max_layer_degree": max_layer_degree,
                            "latency_ms": self.net.latency_ms if n_sent else 0.0})
        return dur
