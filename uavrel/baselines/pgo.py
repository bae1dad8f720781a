"""Pose-graph mode: run a scheme on a g2o pose graph split into robots, and score it.

``dgs`` (:mod:`~uavrel.baselines.dgs`), ``asapp`` (:mod:`~uavrel.baselines.asapp`, started from DGS
capped at 50 + 50 sweeps, BASELINES.md 2.5; its packets and time are included) and ``centralized``
(chordal initialisation, then Levenberg--Marquardt on the chordal objective: the optimum the
others are compared with). The score is the SE-Sync objective f (BASELINES.md 7.2).

Communication and virtual time follow the swarm's accounting (DESIGN.md "Time"), with the robot
graph (robots sharing a separator edge) as the radio graph:

* DGS: a sweep visits the robots colour class by colour class (multicolour GS); a class is one
  phase: the slowest robot's modelled solve (:data:`uavrel.workmeter.COST_US`, sparse LU by
  nonzeros), then TDMA slots for its transmitters (:func:`uavrel.net.tdma.assign_slots`), each
  slot the air time of the largest transmission, plus one latency. A robot that updated sends
  one packet per neighbour robot: 9 (stage 1) or 6 (stage 2) floats per pose that neighbour
  references, a 1-byte initialised flag and a header. The stage's stopping rule is checked by a
  monitor, as in the reference code (no packets).
* ASAPP: its own virtual clock (Poisson ticks; delay = latency + air time, no TDMA). ``detail``
  keeps its cost trace (``history``: virtual s of ASAPP, relaxed and rounded SE-Sync cost) and,
  with a target cost or an ``on_check`` callback, the monitor's scorings (``checks``: virtual s,
  rounded cost, mean updates per robot, packets per robot including the DGS start).
* centralized: every robot but robot 0 sends its poses and edges once (one packet); the time is
  the modelled compute of the solve plus the air time of what was gathered.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from uavrel.baselines import asapp as asapp_mod
from uavrel.baselines.dgs import DgsParams, DgsResult, run_dgs
from uavrel.baselines.linear_gs import GsParams, GsResult
from uavrel.baselines.posegraph import PoseGraph, Split, contiguous_split, sesync_cost
from uavrel.net.tdma import assign_slots
from uavrel.scenario import NetworkConfig
from uavrel.schemes.schedule import phase_air_ms
from uavrel.workmeter import COST_US, modelled_s

SCHEMES = ("dgs", "asapp", "centralized")
#: Header bytes of one emulated packet (source, stage, sweep, count).
HEADER_BYTES = asapp_mod.HEADER_BYTES
#: ASAPP's DGS initialisation: at most 50 rotation and 50 pose sweeps (BASELINES.md 2.5).
ASAPP_INIT = GsParams(max_sweeps=50)


@dataclass
class PgoResult:
    """What ``uavrel pgo`` prints (``--json``: this record as one object)."""

    file: str
    scheme: str
    robots: int
    poses: int
    edges: int
    cost: float                        # SE-Sync objective f (no 1/2)
    iterations: int                    # DGS: sweeps of both stages; ASAPP: mean updates per robot; LM iterations
    packets_per_robot: float
    bytes_per_robot: float
    virtual_time_ms: float
    detail: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class _Tally:
    packets: int = 0
    bytes: int = 0
    virtual_ms: float = 0.0


def dgs_variant(params: DgsParams) -> str:
    """The published algorithm's name for these settings (Choudhary et al. 2017, BASELINES.md 1.1):
    Gauss--Seidel with relaxation 1 is DGS, with another relaxation SOR ("dsor"); Jacobi updates
    are DJ or JOR ("djor")."""
    g = params.rotation.gamma
    if params.rotation.update == "jacobi":
        return "dj" if g == 1.0 else "djor"
    return "dgs" if g == 1.0 else "dsor"


def _charge_stage(res: GsResult, split: Split, pg: PoseGraph, nbrs: dict[int, set[int]], colours: dict[int, int],
                  floats_per_pose: int, net: NetworkConfig, tally: _Tally) -> None:
    refs = {(a, b): len(split.referenced(pg, a, b)) for a in nbrs for b in nbrs[a]}
    for rec in res.records:
        by_colour: dict[int, list[int]] = {}
        for a in rec.updated:
            by_colour.setdefault(colours[a], []).append(a)
        for c in sorted(by_colour):
            active = by_colour[c]
            sizes = {a: sum(HEADER_BYTES + 1 + 8 * floats_per_pose * refs[(a, b)] for b in nbrs[a]) for a in active}
            compute_ms = max(1e-3 * (COST_US["sparse_solve"] + COST_US["sparse_nnz"] * rec.nnz[a] / 1e3)
                             for a in active)
            slots = assign_slots(active, nbrs)
            n_sent = sum(1 for a in active if nbrs[a])
            n_slots = (max(slots.values()) + 1) if slots else 0
            tally.virtual_ms += rec.repeat * (compute_ms + phase_air_ms(n_slots, max(sizes.values()), n_sent, net))
            tally.packets += rec.repeat * sum(len(nbrs[a]) for a in active)
            tally.bytes += rec.repeat * sum(sizes.values())


def _dgs(pg: PoseGraph, split: Split, params: DgsParams, net: NetworkConfig) -> tuple[DgsResult, _Tally]:
    res = run_dgs(pg, split, params)
    tally = _Tally()
    nbrs = split.neighbours(pg)
    _charge_stage(res.rotation, split, pg, nbrs, res.colours, 9, net, tally)
    _charge_stage(res.pose, split, pg, nbrs, res.colours, 6, net, tally)
    return res, tally


def run_pgo(pg: PoseGraph, robots: int, scheme: str, *, file: str = "", dgs: DgsParams = DgsParams(),
            asapp: asapp_mod.AsappParams = asapp_mod.AsappParams(), net: NetworkConfig = NetworkConfig(),
            on_check: Callable[[float, float], None] | None = None) -> PgoResult:
    """Run ``scheme`` on ``pg`` split contiguously into ``robots`` robots (ValueError for a bad
    scheme or robot count); ``on_check`` goes to :func:`~uavrel.baselines.asapp.run_asapp`."""
    if scheme not in SCHEMES:
        raise ValueError(f"unknown scheme {scheme!r}; expected one of {', '.join(SCHEMES)}")
    split = contiguous_split(pg.n, robots)
    head = dict(file=file, scheme=scheme, robots=robots, poses=pg.n, edges=pg.m)
    if scheme == "dgs":
        res, tally = _dgs(pg, split, dgs, net)
        return PgoResult(**head, cost=sesync_cost(pg, res.R, res.t),
                         iterations=res.rotation.sweeps + res.pose.sweeps,
                         packets_per_robot=tally.packets / robots, bytes_per_robot=tally.bytes / robots,
                         virtual_time_ms=tally.virtual_ms,
                         detail={"rotation_sweeps": res.rotation.sweeps, "pose_sweeps": res.pose.sweeps,
                                 "rotation_converged": res.rotation.converged, "pose_converged": res.pose.converged,
                                 "rotation_at_floor": res.rotation.at_floor, "pose_at_floor": res.pose.at_floor,
                                 "colours": len(set(res.colours.values())), "weights": dgs.weights,
                                 "eta_r": dgs.rotation.eta, "eta_p": dgs.pose.eta, "gamma": dgs.rotation.gamma,
                                 "variant": dgs_variant(dgs)})
    if scheme == "asapp":
        init_params = DgsParams(ASAPP_INIT, ASAPP_INIT, dgs.weights)
        d, tally = _dgs(pg, split, init_params, net)
        init_cost = sesync_cost(pg, d.R, d.t)
        a = asapp_mod.run_asapp(pg, split, d.R, d.t, asapp, on_check=on_check)
        return PgoResult(**head, cost=sesync_cost(pg, a.R, a.t), iterations=int(round(np.mean(a.updates))),
                         packets_per_robot=(tally.packets + sum(a.sent)) / robots,
                         bytes_per_robot=(tally.bytes + sum(a.sent_bytes)) / robots,
                         virtual_time_ms=tally.virtual_ms + 1e3 * a.virtual_time_s,
                         detail={"init_cost": init_cost, "init_sweeps": d.rotation.sweeps + d.pose.sweeps,
                                 "init_packets_per_robot": tally.packets / robots,
                                 "init_virtual_time_ms": tally.virtual_ms, "updates": a.updates,
                                 "lost": a.lost, "stop": a.stop, "max_lipschitz": a.max_lipschitz,
                                 "step": asapp.step, "rate_hz": asapp.rate_hz, "loss": asapp.loss,
                                 "seed": asapp.seed, "duration_s": asapp.duration_s, "rank": asapp.rank,
                                 "variant": asapp.variant, "target_cost": asapp.target_cost,
                                 "asapp_virtual_time_s": a.virtual_time_s,
                                 "history": [[s, 2 * c, f] for s, c, f in a.history],
                                 "checks": [[s, f, u, (tally.packets + m) / robots] for s, f, u, m in a.checks]})
    return _centralized(pg, split, head, net)


def _centralized(pg: PoseGraph, split: Split, head: dict, net: NetworkConfig) -> PgoResult:
    from uavrel.graph.g2o import G2oGraph, chordal_initial, g2o_problem
    from uavrel.graph.factors import RelativePose
    from uavrel.graph.problem import compile_problem
    from uavrel.graph.solver import LMParams, solve
    from uavrel.lie import Pose

    poses = {k: Pose(pg.R0[k], pg.t0[k]) for k in range(pg.n)}
    info = np.zeros((pg.m, 6, 6))       # isotropic information with the same kappa and tau
    info[:, :3, :3] = (pg.tau / 1.0)[:, None, None] * np.eye(3)
    info[:, 3:, 3:] = (2.0 * pg.kappa)[:, None, None] * np.eye(3)
    edges = [RelativePose(int(a), int(b), Pose(R, t), I) for a, b, R, t, I in zip(pg.i, pg.j, pg.R, pg.t, info)]
    g = G2oGraph(poses, edges)
    t0 = modelled_s()
    init = chordal_initial(g, anchor=0)
    res = solve(compile_problem(g2o_problem(g, "chordal", anchor=0)), init,
                params=LMParams(max_iterations=400, cost_rel_tol=1e-10))
    compute_ms = 1e3 * (modelled_s() - t0)
    st = {**res.states, 0: init[0]}
    R = np.array([st[k].R for k in range(pg.n)]); t = np.array([st[k].t for k in range(pg.n)])
    robots = split.robots
    sent = [(HEADER_BYTES + 8 * (12 * int(np.sum(split.owner[pg.i] == a)) + 2 * int(np.sum(split.owner[pg.i] == a))
             + 12 * len(split.poses(a)))) for a in range(1, robots)]
    air = sum(phase_air_ms(1, b, 1, net) for b in sent)
    return PgoResult(**head, cost=sesync_cost(pg, R, t), iterations=res.iterations,
                     packets_per_robot=(robots - 1) / robots, bytes_per_robot=sum(sent) / robots,
                     virtual_time_ms=compute_ms + air, detail={"status": res.status, "converged": res.converged})
