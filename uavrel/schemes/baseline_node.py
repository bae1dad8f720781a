"""One UAV's side of the DGS and ASAPP baselines (BASELINES.md sections 1-2), after LTI.

LTI runs as for every scheme: its Init_cmds carry the measurements and features (so each UAV
verifies its common views) and place the UAVs. Then the scheme's order
(:func:`uavrel.schemes.orders.dgs`, :func:`~uavrel.schemes.orders.asapp`) drives this iterator:

* DGS stage 0 (rotations): at its turn a UAV replaces its relaxed rotation ``M`` by the weighted
  mean of its neighbours' predictions (:func:`uavrel.baselines.onepose.dgs_rotation`), using only
  neighbours that have sent one in this stage (flagged initialisation), and broadcasts it
  (:class:`~uavrel.schemes.messages.DgsState`, 9 numbers). UAV 1 is the anchor, fixed at the
  identity (the project's gauge, instead of the code's unit prior), known to all and silent.
* DGS stages 1.. (pose passes): each UAV projects its and its neighbours' last ``M`` onto SO(3)
  (no extra message), then solves its 6x6 linearised system
  (:func:`~uavrel.baselines.onepose.dgs_pose`) and broadcasts ``delta = (theta, t)``. Pass 1
  linearises the ranges at LTI's positions, each later pass at the previous pass's result
  ("DGS (range-extended)", BASELINES.md 1.6).
* A UAV that no neighbour's value reaches in a stage skips its turn; after stage 0 such a UAV (no
  common view to an initialised UAV) keeps LTI's rotation -- our fallback, not in the paper.
* ASAPP: DGS's stages (capped) as its initialisation, then in each window of its Poisson clock
  (:func:`poisson_ticks`: ``Poisson(rate x window)`` ticks, drawn from the seed, the UAV and the
  window) one Riemannian gradient step per tick on its own variables with its neighbours' newest
  copies, and one broadcast (:class:`~uavrel.schemes.messages.AsappState`) per window in its
  TDMA slot. A lost message leaves a stale copy. Ticks inside one window see the same copies
  (messages land at the window's end): staleness of at most one window.

Modelled compute (uavrel/workmeter.py): a DGS turn or an ASAPP window is charged one
evaluation (``eval``, about half a millisecond): the closed-form average, the 6x6 solve or a
window's few 12-variable gradient steps cost about that much numpy time.

``settled`` (DGS, read by the order as the monitor of the stopping rule): the UAV skipped its turn,
or its update changed its value by at most ``eta`` (``eta_r`` in stage 0, ``eta_p`` after) and was
not its first in the stage.
"""

from __future__ import annotations

import logging

import numpy as np

from uavrel.baselines import onepose
from uavrel.lie import Pose, project_so3, so3_exp
from uavrel.rng import rng_for
from uavrel.schemes.messages import AsappState, DgsState
from uavrel.schemes.nodestate import Estimate, Neighbourhood, NodeConfig
from uavrel.workmeter import charge

log = logging.getLogger(__name__)

_I = np.eye(3)


def poisson_ticks(seed: int, uav: int, window: int, rate_hz: float, window_ms: float) -> int:
    """How often UAV ``uav``'s clock ticks in ASAPP window ``window`` (1-based)."""
    return int(rng_for(seed, "asapp-clock", uav, window).poisson(rate_hz * window_ms * 1e-3))


class BaselineIterator:
    """DGS or ASAPP (``cfg.baseline``) on one UAV, on the shared :class:`Estimate`."""

    def __init__(self, uav: int, cfg: NodeConfig, nbhd: Neighbourhood, est: Estimate, placement) -> None:
        self.uav = uav
        self.cfg = cfg
        self.nbhd = nbhd
        self.est = est
        self.placement = placement
        self.built = False
        self.stage = 0
        self.iteration = 0
        self.settled = False
        self.sweep = 0
        self.window = 0
        self.edges: onepose.Edges | None = None
        self.nbrs: set[int] = set()
        self._first = True                        # no update yet in this stage
        #: ASAPP's constant step times this UAV's Lipschitz bound, where that exceeds 1 (the step
        #: the convergence theorem allows is below 1 / L); None otherwise
        self.step_ratio: float | None = None
        self.M: np.ndarray | None = None
        self.Mn: dict[int, np.ndarray] = {}
        self.delta = np.zeros(6)
        self.dn: dict[int, np.ndarray] = {}
        self.last_dn: dict[int, np.ndarray] = {}  # neighbours' deltas of the previous pose pass
        self.Rhat: dict[int, np.ndarray] = {}
        self.t_lin: dict[int, np.ndarray] = {}
        self.lti: dict[int, Pose] = {}
        self.vars: onepose.AsappVars | None = None
        self.X: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.Xk: dict[int, int] = {}
        self.s_of: dict[tuple[int, int], float] = {}
        self.gamma = cfg.asapp_step               # ASAPP's step (asapp_step_rule)

    @property
    def n_dgs(self) -> int:
        return self.cfg.dgs_stages

    # ------------------------------------------------------------------ set-up
    def build(self) -> None:
        """The measurements touching this UAV, from what LTI left (call once LTI has ended). LTI's
        guesses and yaw-ambiguous non-members do not take part (as in the paper's schemes)."""
        self.built = True
        nbhd, cfg = self.nbhd, self.cfg
        if self.est.pose is None or self.placement.guess or not self.placement.member:
            self.est.stopped = True
            return
        for e in nbhd.common_views.values():
            nbhd.add(e)
        others = nbhd.members_heard() | ({cfg.root} if cfg.root in nbhd.heard else set())
        ms = nbhd.graph_known.touching(self.uav, others)
        own = self.placement.init_pose or self.est.pose
        self.lti = {j: nbhd.heard[j].pose for j in others}
        self.lti[self.uav] = own
        if cfg.root in self.lti:
            self.lti[cfg.root] = Pose.identity()
        self.edges = onepose.edges_of(self.uav, ms.common_views, ms.detections, ms.ranges, nbhd.camera,
                                      {j: p.t for j, p in self.lti.items()})
        self.nbrs = self.edges.others() - {self.uav}
        if not self.nbrs:
            self.est.stopped = True
            return
        self._start_stage()
        self.gamma = cfg.asapp_step
        if cfg.baseline == "asapp":
            L = onepose.asapp_lipschitz(self.uav, self.edges)
            if cfg.asapp_step_rule == "lipschitz":
                self.gamma = min(cfg.asapp_step, 1.0 / L)
            elif cfg.asapp_step * L > 1.0 and not self.est.stopped:    # the root never steps
                # reported once for the run, over every UAV (the summary's asapp_step_over_bound)
                self.step_ratio = cfg.asapp_step * L
                log.debug("UAV %d: ASAPP step %.3g x Lipschitz bound %.3g = %.3g > 1: may diverge",
                          self.uav, cfg.asapp_step, L, self.step_ratio)

    def _root_values(self) -> None:
        root = self.cfg.root
        if root in self.nbrs:
            self.Mn[root] = _I.copy()
            self.dn[root] = np.zeros(6)

    def _start_stage(self) -> None:
        self._first = True
        self.settled = False
        self.sweep = 0
        self.Mn, self.dn = {}, {}
        self._root_values()

    # ------------------------------------------------------------------ stages
    def next_stage(self) -> None:
        """The planner's ``stage`` phase: finish this stage, start the next (or stop)."""
        if self.edges is None or self.est.stopped:
            return
        if self.stage == 0:
            self.Rhat = {j: (project_so3(self.Mn[j]) if j in self.Mn else self.lti[j].R) for j in self.nbrs}
            self.Rhat[self.uav] = project_so3(self.M) if self.M is not None else self.lti[self.uav].R
            self.t_lin = {j: self.lti[j].t for j in self.lti}
            self.delta = np.zeros(6)
        elif self.stage < self.n_dgs:
            self._end_pass()
        self.stage += 1
        if self.stage < self.n_dgs:
            if self.stage > 1:
                self.t_lin = {**self.t_lin, **{j: d[3:].copy() for j, d in self.last_dn.items()},
                              self.uav: self.delta[3:].copy()}
            self._start_stage()
            return
        if self.cfg.baseline == "asapp" and self.stage == self.n_dgs:
            self._start_asapp()
            return
        self.est.stopped = True

    def _end_pass(self) -> None:
        """A pose pass ends: this UAV's estimate, and what it knows of its neighbours'."""
        self.last_dn = {j: d.copy() for j, d in self.dn.items()}
        if not self._first:
            R, t = onepose.retract(self.Rhat[self.uav], self.delta)
            self.est.pose = Pose(R, t)

    def _start_asapp(self) -> None:
        pose = self.est.pose
        self.vars = onepose.AsappVars(pose.R.copy(), pose.t.copy(), {})
        for j in self.nbrs:
            if j in self.last_dn:
                d = self.last_dn[j]
                self.X[j] = (self.Rhat[j] @ so3_exp(d[:3]), d[3:].copy())
            else:
                self.X[j] = (self.lti[j].R, self.lti[j].t.copy())
        for e in self.edges.bearing:
            pa = self.vars.p if e.a == self.uav else self.X[e.a][1]
            pb = self.vars.p if e.b == self.uav else self.X[e.b][1]
            s = float(np.linalg.norm(pb - pa))
            self.s_of[(e.a, e.b)] = s
            if e.a == self.uav:
                self.vars.s[e.b] = s
        self.settled = False

    # ------------------------------------------------------------------ steps
    def step(self) -> DgsState | AsappState | None:
        """This UAV's turn (DGS) or window (ASAPP); the message to broadcast (None: nothing)."""
        if self.est.stopped or self.edges is None:
            return None
        charge("eval")
        if self.stage < self.n_dgs:
            return self._dgs_step()
        return self._asapp_step()

    def _dgs_step(self) -> DgsState | None:
        cfg = self.cfg
        self.sweep += 1
        unit = cfg.dgs_weights == "unit"
        if self.stage == 0:
            new = onepose.dgs_rotation(self.uav, self.edges, self.Mn, unit)
            old = self.M
            eta = cfg.dgs_eta_r
        else:
            usable = {j: d for j, d in self.dn.items()}
            if not usable:
                new = None
            else:
                new = onepose.dgs_pose(self.uav, self.edges, self.Rhat, usable, self.t_lin, self.delta, unit)
            old = None if self._first else self.delta
            eta = cfg.dgs_eta_p
        if new is None:                           # no neighbour's value yet: skip the turn
            self.settled = True
            return None
        if old is not None and cfg.dgs_gamma != 1.0:
            new = (1.0 - cfg.dgs_gamma) * old + cfg.dgs_gamma * new
        change = float(np.linalg.norm(new - old)) if old is not None else float("inf")
        self.settled = not self._first and change <= eta
        self._first = False
        self.iteration += 1
        if self.stage == 0:
            self.M = new
            vals = new.reshape(9)
        else:
            self.delta = new
            vals = new
        return DgsState(self.uav, self.stage, self.sweep, tuple(float(x) for x in vals))

    def _asapp_step(self) -> AsappState | None:
        cfg, v = self.cfg, self.vars
        self.window += 1
        ticks = poisson_ticks(cfg.seed, self.uav, self.window, cfg.asapp_rate_hz, cfg.asapp_window_ms)
        if ticks == 0 or v is None:
            return None
        for _ in range(ticks):
            X = {**self.X, self.uav: (v.Y, v.p)}
            s_of = {**self.s_of, **{(self.uav, j): s for j, s in v.s.items()}}
            gY, gp, gs = onepose.asapp_gradient(self.uav, self.edges, X, s_of)
            onepose.asapp_step(v, gY, gp, gs, self.gamma)
            self.iteration += 1
        R, t = onepose.rounded(v)
        self.est.pose = Pose(R, t)
        return AsappState(self.uav, self.iteration, tuple(float(x) for x in (*v.Y.reshape(9), *v.p)),
                          tuple(sorted((j, float(s)) for j, s in v.s.items())))

    # ------------------------------------------------------------------ messages
    def absorb(self, msg: DgsState | AsappState) -> None:
        """A neighbour's value (from a UAV it does not use, or of another stage: ignored)."""
        j = msg.src
        if j not in self.nbrs or self.edges is None:
            return
        if isinstance(msg, DgsState):
            if msg.stage != self.stage:
                return
            if self.stage == 0:
                self.Mn[j] = np.asarray(msg.values).reshape(3, 3)
            else:
                self.dn[j] = np.asarray(msg.values)
            return
        if self.vars is None or msg.k <= self.Xk.get(j, -1):
            return
        self.Xk[j] = msg.k
        x = np.asarray(msg.x)
        self.X[j] = (x[:9].reshape(3, 3), x[9:].copy())
        for b, s in msg.scales:
            if (j, b) in self.s_of:
                self.s_of[(j, b)] = s
