"""One UAV's local iterations: its local graph, one local solve per iteration step, the stopping rule.

:meth:`LocalIterator.build` turns what the node heard during LTI into its local graph
(:func:`uavrel.graph.localgraph.build_local_graph`, NBM or PBM, eqs. 8-9) and compiles it;
:meth:`LocalIterator.step` is one local solve against the neighbours' latest broadcast states
(eqs. 11-13 are this step under different schedules), with the PBM gauge (:func:`realign`), the
optional NBM polish and relaxation, and the paper's stopping rule (:func:`objective_settled`).
"""

from __future__ import annotations

import numpy as np

from uavrel.graph.localgraph import LocalGraph, build_local_graph, observation_neighbours
from uavrel.graph.measurements import PosePrior
from uavrel.graph.problem import CompiledProblem, Problem, compile_problem
from uavrel.graph.solver import solve
from uavrel.lie import Pose, geodesic_deg, project_so3
from uavrel.schemes.messages import StateRefresh
from uavrel.schemes.nodestate import Estimate, Neighbourhood, NodeConfig
from uavrel.schemes.variants import relax_step
from uavrel.workmeter import charge


def objective_settled(prev: float, cost: float, rel_tol: float, abs_tol: float) -> bool:
    """The paper's stopping rule: the change of the local objective under a threshold.

    Relative (``rel_tol``) plus an absolute floor (``abs_tol``, cost units) at numerical zero: a
    node whose local graph it fits exactly sees its cost shrink tenfold each round for ever, a
    relative change of 0.9 that the relative rule alone never accepts. The floor sits at
    numerical zero so that it decides only for such nodes.
    """
    return abs(prev - cost) <= rel_tol * cost + abs_tol


def moved_beyond(a: Pose, b: Pose, t_m: float, rot_rad: float) -> bool:
    """Event-triggered sending: has the state moved from ``b`` (the one last sent) to ``a`` by at
    least ``t_m`` in position or ``rot_rad`` in rotation? Both thresholds 0: always (the paper
    sends every iteration)."""
    if t_m <= 0.0 and rot_rad <= 0.0:
        return True
    dt = float(np.linalg.norm(a.t - b.t))
    dr = float(np.radians(geodesic_deg(a.R, b.R)))
    return dt >= t_m or dr >= rot_rad


def realign(pose: Pose, solved: dict[int, Pose], broadcast: dict[int, Pose], ids: tuple[int, ...]) -> Pose:
    """Undo the rigid motion a root-less PBM patch made as a whole.

    Only the root fixes the gauge; a patch without it is held in place by its neighbour
    priors alone, and whatever rigid motion the solve gives the whole patch is drift, not
    information. The rigid transform that maps the solved neighbours back onto their
    broadcast states (rotation: projection of the summed corrections; translation: mean)
    is applied to this node's result, so it keeps only its place *relative* to them.
    """
    M = np.zeros((3, 3))
    for j in ids:
        M += broadcast[j].R @ solved[j].R.T
    R = project_so3(M)
    t = np.mean([broadcast[j].t - R @ solved[j].t for j in ids], axis=0)
    return Pose(R @ pose.R, R @ pose.t + t)


class LocalIterator:
    """The local graph of one UAV and its iteration steps, on the shared :class:`Estimate`."""

    def __init__(self, uav: int, cfg: NodeConfig, nbhd: Neighbourhood, est: Estimate) -> None:
        self.uav = uav
        self.cfg = cfg
        self.nbhd = nbhd
        self.est = est
        self.graph: LocalGraph | None = None
        self.problem: CompiledProblem | None = None   # the compiled local graph (None: nothing to solve)
        self.iteration = 0
        self.cost: float | None = None
        self._settled = 0                 # consecutive rounds whose objective change was under the threshold
        self._last_step: np.ndarray | None = None     # momentum: previous local step (tangent)
        self._polish_cp: CompiledProblem | None = None
        # online periods: carried into this period from the last one (NodeConfig.warm_stop), and the
        # state its neighbours hold for it (its Init_cmd's, then its last StateRefresh_cmd's), against
        # which event-triggered sending (NodeConfig.send_threshold_m) measures its moves
        self.warm = False
        self.sent: Pose | None = None
        self.skipped = 0                  # iterations whose StateRefresh_cmd the threshold held back

    @property
    def built(self) -> bool:
        return self.graph is not None

    def build(self) -> None:
        """Build and compile the local graph from what LTI left (call once LTI has ended).

        Who takes part (``NodeConfig.members``): never LTI's guesses (their positions came through
        a guessed yaw; inside PBM patches they would drag their determined members along). A
        yaw-ambiguous UAV with a pinned position does by default: the centralized problem holds
        it, and its ranges and detections pin its neighbours too. A node with nothing to solve
        stops."""
        nbhd, cfg = self.nbhd, self.cfg
        cands = nbhd.members_heard()
        # common-view edges among neighbours (PBM): this node holds both feature sets
        if cfg.model == "pbm":
            nb = sorted(cands)
            for x, a in enumerate(nb):
                for b in nb[x + 1:]:
                    d = nbhd.range_between(a, b)
                    if d is None:
                        continue
                    e = nbhd.cv_fn(a, nbhd.heard[a].features, b, nbhd.heard[b].features, d)
                    if e is not None:
                        nbhd.add(e)
        for e in nbhd.common_views.values():
            nbhd.add(e)
        charge("graph_build")
        known = nbhd.graph_known
        neighbours = observation_neighbours(self.uav, known, cands)
        self.graph = build_local_graph(self.uav, cfg.model, neighbours, known, cfg.root)
        if self.graph.free and self.est.pose is not None:
            own_prior = (self.uav,) if self.est.carried is not None and self.uav in self.graph.free else ()
            self.problem = compile_problem(Problem(
                free=self.graph.free, fixed=self.graph.fixed, measurements=self.graph.measurements,
                camera=nbhd.camera, prior_ids=own_prior + self.graph.prior_ids, robust=cfg.robust,
                positions=nbhd.own_positions(cfg.gnss_prior),
            ))
        else:
            self.est.stopped = True

    def step(self) -> StateRefresh | None:
        """One local solve and the stopping rule; the StateRefresh_cmd to send (None: nothing done)."""
        est, cfg, states_nb = self.est, self.cfg, self.nbhd.states
        if est.stopped or self.problem is None or est.pose is None:
            return None
        g = self.graph
        assert g is not None
        states = {j: states_nb[j] for j in g.neighbours}
        states[self.uav] = est.pose
        if cfg.root in g.fixed and cfg.root not in states:
            states[cfg.root] = Pose.identity()
        priors = [PosePrior(j, states_nb[j], cfg.prior_sigma_rot_rad, cfg.prior_sigma_t_m) for j in g.prior_ids]
        if self.uav in self.problem.problem.prior_ids:
            assert est.carried is not None
            priors.append(est.carried)      # the carried prediction (motion.prior_sigma_m)
        res = solve(self.problem, states, priors, cfg.lm)
        old = est.pose
        est.pose = res.states[self.uav]
        ref = tuple(j for j in g.prior_ids if j not in self.nbhd.guesses)   # guesses move freely in a patch
        if ref and cfg.root not in g.fixed and cfg.pbm_gauge == "align":
            est.pose = realign(est.pose, res.states, states_nb, ref)
        if cfg.model == "pbm" and (cfg.polish or self.problem.problem.positions):
            # a GNSS prior's pull on the patch is mostly a rigid motion, which realign undoes as
            # drift: the NBM solve of the own pose against the neighbours' states puts it back,
            # weighed against the measurements to them (block descent on the global cost). A carried
            # prior (motion.prior_sigma_m) does not force it: on flight-20 the polish alone worsens
            # the error (docs/ARCHITECTURE.md "Online periods"), and realign leaves the prior's pull on
            # the UAV's place relative to its neighbours
            est.pose = self._polish(est.pose)
        if cfg.relax != 1.0 or cfg.momentum != 0.0:
            est.pose, self._last_step = relax_step(old, est.pose, cfg.relax, cfg.momentum, self._last_step)
        prev, self.cost = self.cost, res.cost
        self.iteration += 1
        warm_first = cfg.warm_stop and self.warm and prev is None
        if warm_first:
            # a warm start's first round: the solve's own change, from the objective at the carried start
            # (against the neighbours' current states) to its result -- the paper's rule on one round
            prev = res.initial_cost
        if prev is not None and not cfg.global_stop:
            settled = objective_settled(prev, res.cost, cfg.stop_rel_tol, cfg.stop_abs_tol)
            if cfg.warm_stop and self.warm and (cfg.send_threshold_m > 0 or cfg.send_threshold_rad > 0):
                # a warm start whose solve moved it less than the sending threshold: it would send
                # nothing, so while its neighbours send nothing either its next solve would repeat this one
                settled = settled or not moved_beyond(est.pose, old, cfg.send_threshold_m, cfg.send_threshold_rad)
            self._settled = self._settled + 1 if settled else 0
            min_rounds = 1 if cfg.warm_stop and self.warm else cfg.min_rounds
            if self.iteration >= min_rounds and self._settled >= cfg.stop_patience:
                est.stopped = True
        if self.iteration >= cfg.max_rounds:
            est.stopped = True
        if self.sent is not None and not moved_beyond(est.pose, self.sent, cfg.send_threshold_m,
                                                      cfg.send_threshold_rad):
            self.skipped += 1
            return None           # its neighbours keep the state it last sent
        self.sent = est.pose
        return StateRefresh(self.uav, self.iteration, est.pose)

    def _polish(self, pose: Pose) -> Pose:
        """NBM solve of this UAV alone against its neighbours' broadcast states, from ``pose``.

        PBM's fixed point is not the centralized optimum (DESIGN.md); NBM's is (a block-coordinate
        minimiser of the global cost). Finishing every PBM step with an NBM solve keeps PBM's
        faster transient and NBM's fixed point, at no extra communication.
        """
        g = self.graph
        assert g is not None
        if self._polish_cp is None:
            nb = set(g.neighbours) | ({self.cfg.root} if self.cfg.root in g.fixed else set())
            ms = self.nbhd.graph_known.touching(self.uav, nb)
            self._polish_cp = compile_problem(Problem(free=(self.uav,), fixed=frozenset(nb), measurements=ms,
                                                      camera=self.nbhd.camera, robust=self.cfg.robust,
                                                      positions=self.nbhd.own_positions(self.cfg.gnss_prior),
                                                      prior_ids=(self.uav,) if self.est.carried else ()))
        states = {j: self.nbhd.states.get(j, Pose.identity()) for j in self._polish_cp.ids[1:]}
        states[self.uav] = pose
        carried = (self.est.carried,) if self.est.carried is not None else ()
        return solve(self._polish_cp, states, carried, self.cfg.lm).states[self.uav]
