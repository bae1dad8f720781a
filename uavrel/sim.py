"""The in-process reference executor: every node in one process, messages in memory.

It runs the same :class:`~uavrel.schemes.node.Node` step functions and the same
:class:`~uavrel.schemes.schedule.Planner` as the swarm runtime, passes every radio
message through the real codec and the receiver-side link model, and records the same
trace events, so a run directory from either executor reads the same.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from uavrel.clock import CpuClock, wall_time_ns
from uavrel.graph.measurements import MeasurementSet
from uavrel.graph.problem import Problem, compile_problem
from uavrel.graph.solver import LMParams, LMResult, solve
from uavrel.lie import Pose
from uavrel.net.codec import decode, encode
from uavrel.net.link import LinkModel
from uavrel.scenario import Scenario
from uavrel.schemes.node import LTI_KINDS, Node, NodeConfig, Phase, PhaseReport
from uavrel.schemes.schedule import Planner
from uavrel.sensors.suite import OwnMeasurements, SensorSuite
from uavrel.workmeter import compute_clock

ProgressFn = Callable[[dict], None]

#: Stop reasons that count as converged: every node that iterates stopped by the threshold.
CONVERGED_STOPS = ("root", "threshold", "nothing_to_solve", "uninitialised", "lti_guess", "lti_yaw_ambiguous")


#: Stop reasons of a UAV that holds an estimate of its own (LTI placed it, not as a guess) and so
#: counts towards the quorum; "died" / "dropped" are a swarm's crashed and dropped UAVs.
ESTIMATED_STOPS = ("root", "threshold", "nothing_to_solve", "round_limit", "running")
LOST_STOPS = ("died", "dropped", "no_final_record")


def quorum_needed(n_uavs: int) -> int:
    """More than half of the UAVs (docs/RUNTIME.md, "Verdict and exit codes")."""
    return n_uavs // 2 + 1


def verdict(stop_reasons: dict[int, str], n_uavs: int) -> tuple[bool, str]:
    """The run's verdict, the same rule in both executors: converged only when a quorum (more than
    half of the ``n_uavs``) is alive to the end and holds an estimate of its own, and every alive UAV
    stopped by the rule (:data:`CONVERGED_STOPS`). Returns (converged, one line saying why not)."""
    alive = {i: r for i, r in stop_reasons.items() if r not in LOST_STOPS}
    lost = sorted(i for i in stop_reasons if i not in alive) + \
        [i for i in range(1, n_uavs + 1) if i not in stop_reasons]
    estimated = [i for i, r in alive.items() if r in ESTIMATED_STOPS]
    need = quorum_needed(n_uavs)
    if len(estimated) < need:
        why = f"no quorum: {len(estimated)} of {n_uavs} UAVs alive with an estimate, {need} needed"
        if lost:
            why += f" ({len(lost)} crashed or dropped: {', '.join(map(str, lost[:10]))})"
        return False, why
    running = sorted(i for i, r in alive.items() if r not in CONVERGED_STOPS)
    if running:
        return False, (f"did not converge: {len(running)} UAV(s) did not stop by the rule "
                       f"(round limit or still running): {', '.join(map(str, running[:10]))}")
    return True, ""


def stop_reason(n: Node, max_rounds: int) -> str:
    """Why a node ended (the same rule in both executors); see :data:`CONVERGED_STOPS`."""
    if n.is_root:
        return "root"
    if n.pose is None:
        return "uninitialised"
    if n.guess:
        return "lti_guess"
    if not n.member:
        return "lti_yaw_ambiguous"
    if n.iteration >= max_rounds:
        return "round_limit"
    if n.stopped:
        return "threshold" if n.iteration > 0 else "nothing_to_solve"
    return "running"


def sync_cycles(s: Scenario) -> bool:
    """Does the planner end each round with a convergecast + broadcast (schemes/sync.py)?"""
    return s.estimation.scheme != "centralized" and (s.estimation.coarse or s.estimation.stop == "global")


def make_planner(s: Scenario, ids: list[int], comm: dict[int, set[int]], scheme: str | None = None) -> Planner:
    """The planner of a run, as the in-process executor and the scheduler process both build it
    (centralized runs LTI under the parallel schedule)."""
    scheme = scheme or s.estimation.scheme
    return Planner("parallel" if scheme == "centralized" else scheme, ids, comm, s.network, s.time.compute_scale,
                   s.estimation.max_rounds, sync=sync_cycles(s))


def node_config(s: Scenario) -> NodeConfig:
    """Node settings from the scenario (PBM priors: prior_sigma_scale x the sensor sigmas)."""
    e = s.estimation
    return NodeConfig(
        model=e.model, root=1, max_rounds=e.max_rounds, stop_rel_tol=e.stop_rel_tol, stop_abs_tol=e.stop_abs_tol,
        min_rounds=e.min_rounds, stop_patience=e.stop_patience,
        prior_sigma_rot_rad=math.radians(s.sensors.common_view.sigma_rot_deg) * e.prior_sigma_scale,
        prior_sigma_t_m=s.sensors.uwb.sigma_m * e.prior_sigma_scale,
        lm=LMParams(max_iterations=e.local_lm_iterations, cost_rel_tol=e.local_cost_rel_tol, step_tol=1e-9),
        robust=None if e.robust == "none" else e.robust, pbm_gauge=e.pbm_gauge,
        coarse=e.coarse, coarse_cell_m=e.coarse_cell_m, coarse_history=e.coarse_history,
        coarse_shift=e.coarse_shift,
        global_stop=e.stop == "global", global_stop_tol=e.global_stop_tol,
        global_stop_patience=e.global_stop_patience, relax=e.relax, momentum=e.momentum, polish=e.polish,
        members=e.members, lti_refine=e.lti_refine, lti_frames=e.lti_frames,
        detection_range_m=s.sensors.detection.range_m if s.sensors.detection.enabled else 0.0,
        miss_penalty=-2.0 * math.log(max(s.sensors.detection.miss_rate, 1e-3)),
    )


def make_node(s: Scenario, suite: SensorSuite, own: OwnMeasurements, cpu: CpuClock | None = None,
              model: str | None = None) -> Node:
    """The estimator of one UAV, exactly as a swarm agent builds it (``cpu``: the compute clock;
    default the scenario's, ``time.compute``)."""
    cpu = cpu or compute_clock(s.time.compute)
    cfg = node_config(s)
    if model is not None:
        cfg = NodeConfig(**{**cfg.__dict__, "model": model})
    return Node(own.uav, own.ranges, own.detections, own.features, suite.camera, cfg, suite.common_view, cpu)


@dataclass
class RunRecord:
    """Everything a run produced, for the summary and the run directory."""

    scheme: str
    model: str
    events: list[dict] = field(default_factory=list)
    states: dict[int, Pose] = field(default_factory=dict)
    lti_states: dict[int, Pose] = field(default_factory=dict)
    layers: dict[int, int] = field(default_factory=dict)
    init_methods: dict[int, str] = field(default_factory=dict)
    guesses: set[int] = field(default_factory=set)      # LTI's last-resort guesses (not estimated)
    edges: dict[str, float] = field(default_factory=dict)
    virtual_ms: float = 0.0
    lti_virtual_ms: float = 0.0
    wall_s: float = 0.0
    converged: bool = False
    verdict: str = ""                                   # why not converged (sim.verdict), one line
    stop_reasons: dict[int, str] = field(default_factory=dict)
    centralized: LMResult | None = None
    sync: list[dict] = field(default_factory=list)      # the root's sync-cycle decisions


class InProcessExecutor:
    """Runs LTI and a scheme's iteration phases for all nodes of a scenario."""

    def __init__(self, scenario: Scenario, suite: SensorSuite | None = None, scheme: str | None = None,
                 model: str | None = None, progress: ProgressFn | None = None, period: int = 0) -> None:
        self.s = scenario
        self.suite = suite or SensorSuite(scenario)
        self.period = period
        self.scheme = scheme or scenario.estimation.scheme
        self.model = model or scenario.estimation.model
        self.progress = progress
        world = self.suite.world
        self.ids = world.ids
        own = {i: self.suite.own(i, period) for i in self.ids}
        self.nodes = {i: make_node(scenario, self.suite, own[i], model=self.model) for i in self.ids}
        self.comm = world.comm_neighbours(period)
        self.link = LinkModel(scenario.network, scenario.seed, {i: p.t for i, p in world.poses(period).items()})
        self.planner = make_planner(scenario, self.ids, self.comm, self.scheme)
        self.seq = {i: 0 for i in self.ids}
        self.record = RunRecord(self.scheme, self.model)

    # ------------------------------------------------------------------
    def _phase(self, phase: Phase) -> dict[int, PhaseReport]:
        ev = self.record.events
        inbox: dict[int, list] = {i: [] for i in self.ids}
        tv_ms = self.planner.virtual_ms
        for i in self.ids:
            msg = self.nodes[i].begin_phase(phase)
            if msg is None:
                continue
            self.seq[i] += 1
            data = encode(msg, self.seq[i], phase.index, phase.slots.get(i, 0), int(tv_ms * 1e6), wall_time_ns())
            self.nodes[i].note_sent(len(data))
            ev.append({"ev": "sent", "uav": i, "type": msg.kind, "seq": self.seq[i], "phase": phase.index,
                       "bytes": len(data), "tv_ms": tv_ms})
            for j in self.ids:
                if j == i:
                    continue
                d = self.link.deliver(i, j, phase.index, len(data))
                if not d.delivered:
                    if d.cause != "out_of_range":
                        ev.append({"ev": "drop", "uav": j, "src": i, "type": msg.kind, "seq": self.seq[i],
                                   "phase": phase.index, "bytes": len(data), "cause": d.cause})
                    continue
                inbox[j].append(decode(data).msg)
                ev.append({"ev": "recv", "uav": j, "src": i, "type": msg.kind, "seq": self.seq[i],
                           "phase": phase.index, "bytes": len(data), "delay_ms": d.delay_ms})
        reports = {i: self.nodes[i].end_phase(phase, inbox[i]) for i in self.ids}
        dur = self.planner.on_reports(phase, reports)
        ev.append({"ev": "phase", "phase": phase.index, "kind": phase.kind, "active": list(phase.active),
                   "slots": phase.n_slots, "duration_ms": dur, "virtual_ms": self.planner.virtual_ms,
                   **self.planner.last_breakdown()})
        for i, r in reports.items():
            n = self.nodes[i]
            if n.pose is not None and (i in phase.active or phase.kind == "lti"):
                ev.append({"ev": "state", "uav": i, "phase": phase.index, "kind": phase.kind,
                           "iteration": r.iteration, "cost": r.cost, "begin_ms": r.begin_s * 1e3, "cpu_ms": r.cpu_s * 1e3,
                           "end_ms": r.end_s * 1e3, "stopped": r.stopped, "layer": r.layer, **n.pose.to_dict()})
        if self.progress:
            self.progress({"phase": phase.index, "kind": phase.kind, "virtual_ms": self.planner.virtual_ms,
                           "running": len(self.planner.running()), "n": len(self.ids),
                           "round": max((r.iteration for r in reports.values()), default=0)})
        return reports

    def run_lti(self) -> None:
        while self.planner.in_lti:
            phase = self.planner.next_phase()
            if phase is None or phase.kind not in LTI_KINDS:
                self._pending = phase
                break
            self._phase(phase)
        else:
            self._pending = None
        rec = self.record
        rec.lti_virtual_ms = self.planner.lti_virtual_ms
        rec.lti_states = {i: n.pose for i, n in self.nodes.items() if n.pose is not None}
        rec.layers = {i: n.layer for i, n in self.nodes.items() if n.layer is not None}
        rec.init_methods = {i: n.init_method for i, n in self.nodes.items() if n.init_method}
        rec.guesses = {i for i, n in self.nodes.items() if n.guess}

    def run_iterations(self) -> None:
        phase = self._pending
        while phase is not None:
            self._phase(phase)
            phase = self.planner.next_phase()
        self._finish()

    def _finish(self) -> None:
        rec = self.record
        for n in self.nodes.values():
            n._finalise_graph()
        rec.states = {i: n.pose for i, n in self.nodes.items() if n.pose is not None}
        rec.virtual_ms = self.planner.virtual_ms
        rec.edges = mean_edges(self.nodes)
        rec.stop_reasons = {i: stop_reason(n, self.s.estimation.max_rounds) for i, n in self.nodes.items()}
        rec.converged, rec.verdict = verdict(rec.stop_reasons, len(self.ids))
        root = self.nodes.get(1)
        rec.sync = list(root.sync.decisions) if root is not None and root.sync is not None else []

    def run(self) -> RunRecord:
        self.run_lti()
        if self.scheme == "centralized":
            clock = compute_clock(self.s.time.compute)
            t0 = clock()
            # LTI's last-resort guesses (trust NONE) are left out here as in the distributed
            # schemes: started from a guess tens of metres off, the joint solve of a 100-UAV
            # formation diverged (docs/ARCHITECTURE.md); they keep their LTI placement.
            placed = {i: p for i, p in self.record.lti_states.items() if not self.nodes[i].guess}
            res = centralized_solve(self.s, self.suite, placed, self.period)
            dt = clock() - t0
            self.record.centralized = res
            self.record.states = {**self.record.lti_states, **res.states}
            self.record.virtual_ms = self.planner.virtual_ms + dt * 1e3 * self.s.time.compute_scale
            self.record.converged = res.converged
            self.record.edges = mean_edges(self.nodes)
            self.record.stop_reasons = {i: "centralized" for i in self.ids}
            return self.record
        self.run_iterations()
        return self.record


def mean_edges(nodes: dict[int, Node]) -> dict[str, float]:
    """Mean per-UAV local-graph edge counts by type (Table I)."""
    tot = {"distance": 0, "detection": 0, "common_view": 0}
    k = 0
    for n in nodes.values():
        n._finalise_graph()
        if n.graph is None:
            continue
        for key, v in n.graph.edge_counts().items():
            tot[key] += v
        k += 1
    return {key: v / max(k, 1) for key, v in tot.items()}


def centralized_problem(s: Scenario, suite: SensorSuite, ids: set[int], period: int = 0) -> tuple[Problem, MeasurementSet]:
    """Every measurement among ``ids`` in one global problem, the root fixed."""
    ms, _ = suite.all_measurements(period)
    ms = ms.between(ids)
    free = tuple(sorted(ids - {1}))
    return Problem(free=free, fixed=frozenset({1}), measurements=ms, camera=suite.camera,
                   robust=None if s.estimation.robust == "none" else s.estimation.robust), ms


def centralized_solve(s: Scenario, suite: SensorSuite, init: dict[int, Pose], period: int = 0,
                      params: LMParams | None = None) -> LMResult:
    """The centralized baseline: same factors, same solver, all measurements, from ``init``."""
    p, _ = centralized_problem(s, suite, set(init), period)
    cp = compile_problem(p)
    states = dict(init)
    states[1] = Pose.identity()
    return solve(cp, states, (), params or LMParams(max_iterations=100, cost_rel_tol=1e-12))
