"""Assembling a run's estimators from its scenario: nodes, the planner, the centralized baseline.

Both executors (and the swarm's agents and scheduler, which are the same classes) build their
:class:`~uavrel.schemes.node.Node` and :class:`~uavrel.schemes.schedule.Planner` here, so the
scenario's estimation settings are read in one place.
"""

from __future__ import annotations

import functools
import math

from uavrel.clock import CpuClock
from uavrel.graph.measurements import MeasurementSet, PositionPrior
from uavrel.graph.problem import Problem, compile_problem
from uavrel.graph.solver import LMParams, LMResult, solve
from uavrel.lie import Pose
from uavrel.scenario import Scenario
from uavrel.schemes.node import Node
from uavrel.schemes.nodestate import NodeConfig
from uavrel.schemes.schedule import Planner
from uavrel.sensors.suite import OwnMeasurements, SensorSuite
from uavrel.workmeter import compute_clock


def sync_cycles(s: Scenario) -> bool:
    """Does the planner end each round with a convergecast + broadcast (schemes/sync.py)?"""
    return s.estimation.scheme != "centralized" and (s.estimation.coarse or s.estimation.stop == "global")


def make_planner(s: Scenario, ids: list[int], comm: dict[int, set[int]], scheme: str | None = None) -> Planner:
    """The planner of a run, as the in-process executor and the scheduler process both build it
    (centralized runs LTI under the parallel schedule)."""
    scheme = scheme or s.estimation.scheme
    return Planner("parallel" if scheme == "centralized" else scheme, ids, comm, s.network, s.time.compute_scale,
                   s.estimation.max_rounds, sync=sync_cycles(s), context={"baseline": baseline_schedule(s)},
                   periods=online_periods(s, scheme))


def online_periods(s: Scenario, scheme: str | None = None) -> int:
    """How many periods a run estimates: ``motion.periods`` for the paper's schemes; one for the
    centralized baseline (solved per period from the distributed run's start, uavrel/periods.py) and
    for DGS and ASAPP (their staged schedules are one-shot)."""
    scheme = scheme or s.estimation.scheme
    return 1 if scheme in ("centralized", "dgs", "asapp") else s.motion.periods


def baseline_schedule(s: Scenario) -> dict:
    """What the dgs and asapp orders read (schemes/orders.py): stages, sweep caps, windows."""
    e = s.estimation
    return {"stages": 1 + e.dgs_range_passes, "max_sweeps": e.dgs_max_sweeps, "init_sweeps": e.asapp_init_sweeps,
            "windows": max(1, math.ceil(e.asapp_duration_s * 1e3 / e.asapp_window_ms - 1e-9))}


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
        members=e.members, lti_refine=e.lti_refine, lti_frames=e.lti_frames, gnss_prior=s.sensors.gnss.prior,
        drop_edges=tuple(e.drop_edges), warm_stop=e.warm_stop, send_threshold_m=e.send_threshold_m,
        send_threshold_rad=math.radians(e.send_threshold_deg),
        carry_prior_t_m=s.motion.prior_sigma_m, carry_prior_rot_rad=math.radians(s.motion.prior_sigma_deg),
        baseline=e.scheme if e.scheme in ("dgs", "asapp") else None, seed=s.seed,
        dgs_stages=1 + e.dgs_range_passes, dgs_eta_r=e.dgs_eta_r, dgs_eta_p=e.dgs_eta_p, dgs_gamma=e.dgs_gamma,
        dgs_weights=e.dgs_weights, asapp_step=e.asapp_step, asapp_step_rule=e.asapp_step_rule, asapp_rate_hz=e.asapp_rate_hz,
        asapp_window_ms=e.asapp_window_ms,
        detection_range_m=s.sensors.detection.range_m if s.sensors.detection.enabled else 0.0,
        miss_penalty=-2.0 * math.log(max(detection_loss(s), 1e-3)),
    )


def detection_loss(s: Scenario) -> float:
    """Probability that a UAV in view goes undetected: a miss, or a detection lost to dropout
    (LTI's negative evidence weighs an absent detection by it)."""
    d = s.sensors.detection
    return 1.0 - (1.0 - d.miss_rate) * (1.0 - d.dropout)


def make_node(s: Scenario, suite: SensorSuite, own: OwnMeasurements, cpu: CpuClock | None = None,
              model: str | None = None, period: int = 0) -> Node:
    """The estimator of one UAV, exactly as a swarm agent builds it (``cpu``: the compute clock;
    default the scenario's, ``time.compute``), for the measurements ``own`` of ``period`` (its
    common views are verified, and cached, as that period's)."""
    cpu = cpu or compute_clock(s.time.compute)
    cfg = node_config(s)
    if model is not None:
        cfg = NodeConfig(**{**cfg.__dict__, "model": model})
    cv = suite.common_view if period == 0 else functools.partial(suite.common_view, period=period)
    return Node(own.uav, own.ranges, own.detections, own.features, suite.camera, cfg, cv, cpu,
                gnss=None if own.gnss is None else PositionPrior(own.gnss.uav, own.gnss.t_m, own.gnss.sigma_m),
                odometry=own.odometry)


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
    if n.baseline is not None:          # DGS / ASAPP: their own schedule ends them (schemes/orders.py)
        return "threshold" if n.stopped and n.iteration > 0 else ("nothing_to_solve" if n.stopped else "running")
    if n.iteration >= max_rounds:
        return "round_limit"
    if n.stopped:
        return "threshold" if n.iteration > 0 else "nothing_to_solve"
    return "running"


def node_edges(n: Node) -> dict[str, int] | None:
    """One UAV's measurements by type: its local graph's edges (Table I), or for a baseline (DGS,
    ASAPP: no local graph) the measurements touching it that it iterates on; None when it has
    neither (a UAV that never iterated)."""
    n.close_lti()
    if n.graph is not None:
        return n.graph.edge_counts()
    if n.baseline is not None and n.baseline.edges is not None:
        e = n.baseline.edges
        return {"distance": len(e.range), "detection": len(e.bearing), "common_view": len(e.pose)}
    return None


def mean_edges(nodes: dict[int, Node]) -> dict[str, float]:
    """Mean per-UAV edge counts by type (:func:`node_edges`) over the UAVs that have any."""
    tot = {"distance": 0, "detection": 0, "common_view": 0}
    k = 0
    for n in nodes.values():
        counts = node_edges(n)
        if counts is None:
            continue
        for key, v in counts.items():
            tot[key] += v
        k += 1
    return {key: v / max(k, 1) for key, v in tot.items()}


def centralized_problem(s: Scenario, suite: SensorSuite, ids: set[int], period: int = 0) -> tuple[Problem, MeasurementSet]:
    """Every measurement among ``ids`` in one global problem, the root fixed."""
    ms, _ = suite.all_measurements(period)
    ms = ms.between(ids).without(s.estimation.drop_edges)
    free = tuple(sorted(ids - {1}))
    return Problem(free=free, fixed=frozenset({1}), measurements=ms, camera=suite.camera,
                   robust=None if s.estimation.robust == "none" else s.estimation.robust,
                   positions=gnss_priors(s, suite, set(free), period)), ms


def gnss_priors(s: Scenario, suite: SensorSuite, ids: set[int], period: int = 0) -> tuple[PositionPrior, ...]:
    """The GNSS fixes of ``ids`` as position priors, when the scenario uses them as priors
    (``sensors.gnss.prior``); none when the fixes are initial values only."""
    if not s.sensors.gnss.prior:
        return ()
    fixes = [suite.gnss(i, period) for i in sorted(ids)]
    return tuple(PositionPrior(f.uav, f.t_m, f.sigma_m) for f in fixes if f is not None)


def centralized_solve(s: Scenario, suite: SensorSuite, init: dict[int, Pose], period: int = 0,
                      params: LMParams | None = None) -> LMResult:
    """The centralized baseline: same factors, same solver, all measurements, from ``init``."""
    p, _ = centralized_problem(s, suite, set(init), period)
    cp = compile_problem(p)
    states = dict(init)
    states[1] = Pose.identity()
    return solve(cp, states, (), params or LMParams(max_iterations=100, cost_rel_tol=1e-12))
