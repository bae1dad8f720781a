"""EKF baseline: range-only formation tracking with the constant-velocity model of the
2018 paper's Definition 1 (BASELINES.md 5).

State: positions of all tracked nodes, then their velocities, X = [p_1..p_n, v_1..v_n]
(metres, m/s), in the tracker's own frame (anchor-free: the frame is whatever the first
realisation gave, carried forward by the prediction). Prediction with A = [[I, dt I], [0, I]]
and discrete white-acceleration noise Q = sigma_a^2 g g^T per axis, g = [dt^2/2, dt] (the
gain of Definition 1's B; ``noise_gain="midpoint"``, the default) or g = [dt^2, dt]
(``"euler"``: a motion integrated velocity first, p += (v + a dt) dt, as the tracking
benchmark's generator does; the benchmark uses it for both filters). sigma_a is a parameter.

Control input (eq. 12's B u, Definition 1). When the caller passes each UAV's world-frame
acceleration for the period (``step(..., controls=)``), the prediction applies it with the
same gain g as the process noise (p += g_p u, v += dt u). The filter's frame is anchor-free
(whatever the first realisation gave), so the world-to-filter rotation is estimated
(:class:`ControlFrame`, ours): the O(3) Procrustes fit of velocity changes in the filter
frame onto u dt over a sliding window (``frame_window`` periods), per period centred (the
common velocity is unobservable). The EKF uses its own velocity changes (posterior minus
previous posterior; measured on seed 99 run 0, R = 55, sigma = 1: frame error 7-20 deg, from
its posterior positions' second differences 30-150 deg); the WCKF uses second differences
of its aligned WCS solutions (wckf module doc). Until that fit exists the control is not applied
and the process noise is ``sigma_a_mps2``; once it is applied, ``sigma_a_control_mps2``
(what the control does not explain). Without controls (the swarm's tracker: UAVs do not
broadcast accelerations) u enters as process noise, as before.

Update: all ranges of the period stacked, h_ij = ||p_i - p_j||, linearised at the
prediction (optionally re-linearised: IEKF), Joseph-form covariance. BASELINES.md suggests
a chi-square(1) gate at 99 % on each range's innovation; it is available (``gate``) but off
by default: on the tracking benchmark (R = 45, sigma = 5) the gated 3-pass IEKF averaged
32 m against 11.7 m ungated, since it rejects the ranges of a UAV whose prediction is off. Gauge directions (global translation, rotation,
reflection) are unobservable; evaluation aligns per period (BASELINES.md 5, option c).

A new node is initialised from its connected component's realisation, aligned to the tracked
nodes of that component (or, at the start, to nothing): MDS-MAP of the shortest-path distances
(``init="mdsmap"``, BASELINES.md 5's plain start; the benchmark's ``ekf``) or MDS-MAP refined by
SMACOF on the component's ranges (``init="mdsmap+smacof"``, ours, the default of the swarm's
tracker; the benchmark's labelled ``ekf+smacof``).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from uavrel.formation.align import procrustes_o3
from uavrel.formation.mds import mds_map
from uavrel.formation.rangegraph import RangeGraph
from uavrel.formation.stress import smacof

CHI2_1_99 = 6.635


@dataclass(frozen=True)
class KfConfig:
    sigma_a_mps2: float = 3.0       # process (white acceleration) noise per axis
    sigma_p0_m: float = 5.0         # initial position sigma
    sigma_v0_mps: float = 10.0      # initial velocity sigma
    range_sigma_m: float = 1.0      # UWB range noise
    gate: bool = False              # chi-square(1) gate; measured to hurt (see module doc)
    iekf_iters: int = 1             # 1 = plain EKF
    min_component: int = 4          # smaller connected components give no update
    noise_gain: str = "midpoint"    # how an acceleration a enters the position over dt: "midpoint"
                                    # a dt^2/2 (Definition 1's B) | "euler" a dt^2 (velocity first)
    sigma_a_control_mps2: float | None = None  # process noise once controls are applied (None:
                                    # sigma_a_mps2): only what the control does not explain
    frame_window: int = 10          # periods of velocity changes in the control-frame fit
    frame_min_age: int = 3          # a node's velocity changes count from its 3rd period on
    init: str = "mdsmap+smacof"     # a new node's start: "mdsmap" | "mdsmap+smacof" (module doc)
    frame_source: str = "velocity"  # "velocity": the filter's velocity changes | "positions":
                                    # second differences of measured positions (record_positions;
                                    # the WCKF's WCS solutions)


# The tracking defaults shared by the benchmark and the swarm's tracker process (one source).
TRACKING_SIGMA_A_MPS2 = 4.0        # the tracking generator's measured per-axis RMS acceleration
                                   # (3.75 m/s^2: random acceleration + wall steering)
TRACKING_NOISE_GAIN = "euler"      # the generator integrates velocity first: p += (v + a dt) dt
TRACKING_SIGMA_A_CONTROL_MPS2 = 2.0  # what known controls leave unexplained (1.85 m/s^2 per axis
                                   # on seed 99: reflections of last resort, collision pushes)


def tracking_kf(range_sigma_m: float, sigma_a_mps2: float = TRACKING_SIGMA_A_MPS2,
                noise_gain: str = TRACKING_NOISE_GAIN,
                sigma_a_control_mps2: float | None = TRACKING_SIGMA_A_CONTROL_MPS2) -> KfConfig:
    """The filter configuration of the tracking benchmark, for EKF and WCKF alike, and of
    ``agents.tracker``: ungated, with the process-noise (and control) gain of the motion."""
    return KfConfig(sigma_a_mps2=sigma_a_mps2, range_sigma_m=range_sigma_m, gate=False,
                    noise_gain=noise_gain, sigma_a_control_mps2=sigma_a_control_mps2)


def acceleration_gain(kind: str, dt: float) -> tuple[float, float]:
    """(position, velocity) gain of an acceleration held over ``dt``: the B of Definition 1
    ("midpoint", dt^2/2) or a velocity-first integration p += (v + a dt) dt ("euler", dt^2).
    Shared by the process noise and the control input of every filter here."""
    if kind == "midpoint":
        return dt * dt / 2.0, dt
    if kind == "euler":
        return dt * dt, dt
    raise ValueError(f"unknown noise gain {kind!r} (midpoint, euler)")


class ControlFrame:
    """World -> filter rotation (O(3)) for the control input, fitted by Procrustes of the
    filter's velocity changes onto the integrated controls u dt (module doc)."""

    def __init__(self, window: int = 10, min_periods: int = 3):
        self.min_periods = min_periods
        self.pairs: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=max(window, 1))
        self.Q: np.ndarray | None = None

    def add(self, dv: np.ndarray, du: np.ndarray) -> None:
        """One period's velocity changes (filter frame) and u dt (world), (k, 3) each."""
        if len(dv) < 3:
            return
        self.pairs.append((dv - dv.mean(axis=0), du - du.mean(axis=0)))
        if len(self.pairs) < self.min_periods:
            return
        A = np.concatenate([p[1] for p in self.pairs])     # world
        B = np.concatenate([p[0] for p in self.pairs])     # filter
        U, _, Vt = np.linalg.svd(A.T @ B)
        self.Q = Vt.T @ U.T                                 # min sum ||B_k - Q A_k||^2, Q in O(3)


class CVState:
    """Constant-velocity state of a growing set of node ids (shared by EKF and WCKF)."""

    def __init__(self, cfg: KfConfig):
        self.cfg = cfg
        self.ids: list[int] = []
        self.index: dict[int, int] = {}
        self.p = np.zeros((0, 3))
        self.v = np.zeros((0, 3))
        self.P = np.zeros((0, 0))      # covariance of [p (3n), v (3n)]
        self.t_s: float | None = None
        self.age = np.zeros(0, dtype=int)  # periods since each node was added
        self.p_cv: np.ndarray | None = None  # this period's prediction without the control term
        self.frame = ControlFrame(cfg.frame_window)
        self._pending: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._snap_now: dict[int, np.ndarray] = {}
        self._snaps: deque[dict[int, np.ndarray]] = deque(maxlen=3)
        self._dt_last = 0.0

    @property
    def n(self) -> int:
        return len(self.ids)

    def mean(self) -> np.ndarray:
        return np.concatenate([self.p.ravel(), self.v.ravel()])

    def set_mean(self, x: np.ndarray) -> None:
        n = self.n
        self.p = x[:3 * n].reshape(n, 3).copy()
        self.v = x[3 * n:].reshape(n, 3).copy()

    def add(self, node_id: int, p: np.ndarray) -> None:
        """Append a node with position ``p`` and zero velocity (large initial covariance)."""
        n = self.n
        old = self.P
        new = np.zeros((6 * (n + 1), 6 * (n + 1)))
        keep_p = np.r_[0:3 * n]
        keep_v = np.r_[3 * (n + 1):3 * (n + 1) + 3 * n]
        src = np.r_[0:6 * n]
        dst = np.concatenate([keep_p, keep_v])
        new[np.ix_(dst, dst)] = old[np.ix_(src, src)]
        pi = np.r_[3 * n:3 * n + 3]
        vi = np.r_[3 * (n + 1) + 3 * n:3 * (n + 1) + 3 * n + 3]
        new[pi, pi] = self.cfg.sigma_p0_m ** 2
        new[vi, vi] = self.cfg.sigma_v0_mps ** 2
        self.P = new
        self.ids.append(int(node_id))
        self.index[int(node_id)] = n
        self.p = np.vstack([self.p, np.asarray(p, dtype=float)[None]])
        self.v = np.vstack([self.v, np.zeros((1, 3))])
        self.age = np.append(self.age, 0)

    def predict(self, t_s: float, controls: Mapping[int, np.ndarray] | None = None) -> None:
        """Eqs. 12-13 (corrected: P <- A P A^T + Q), with eq. 12's B u when ``controls``
        ({id: world-frame acceleration over the period, m/s^2}) are given and the control
        frame is known (module doc)."""
        self._pending = None
        self.p_cv = None
        if self.t_s is None:
            self.t_s = t_s
            return
        dt = max(t_s - self.t_s, 0.0)
        self.t_s = t_s
        n = self.n
        if n == 0 or dt == 0.0:
            return
        self.age = self.age + 1
        gp, gv = acceleration_gain(self.cfg.noise_gain, dt)
        sigma_a = self.cfg.sigma_a_mps2
        if controls:
            has = np.array([i in controls for i in self.ids])
            U = np.array([np.asarray(controls.get(i, np.zeros(3)), dtype=float) for i in self.ids])
            self._pending = (n, self.v.copy(), U * dt, has & (self.age >= self.cfg.frame_min_age))
        self._dt_last = dt
        self.p = self.p + dt * self.v                          # eq. 12: A mu ...
        if controls and self.frame.Q is not None and has.any():
            uf = np.where(has[:, None], U @ self.frame.Q.T, 0.0)
            if self.cfg.sigma_a_control_mps2 is not None and has.all():
                sigma_a = self.cfg.sigma_a_control_mps2
            self.p_cv = self.p.copy()                          # A mu alone (WCKF aligns onto it)
            self.p = self.p + gp * uf                          # ... + B u
            self.v = self.v + gv * uf
        # P <- A P A^T + Q with A = [[I, dt I], [0, I]] written out blockwise (O(n^2), not two
        # dense (6n)^3 products), Q = q [[gp^2 I, gp gv I], [gp gv I, gv^2 I]] on the diagonals
        m = 3 * n
        P = self.P
        top = P[:m] + dt * P[m:]                           # rows of A P: [I, dt I] P
        new = np.empty_like(P)
        new[:m, :m] = top[:, :m] + dt * top[:, m:]         # (A P) A^T, columns likewise
        new[:m, m:] = top[:, m:]
        new[m:, :m] = P[m:, :m] + dt * P[m:, m:]
        new[m:, m:] = P[m:, m:]
        q = sigma_a ** 2
        d = np.arange(m)
        new[d, d] += q * gp * gp
        new[d, m + d] += q * gp * gv
        new[m + d, d] += q * gp * gv
        new[m + d, m + d] += q * gv * gv
        self.P = new

    def record_positions(self, idx: np.ndarray, pos: np.ndarray) -> None:
        """This period's measured positions of state nodes ``idx`` (filter frame; the WCKF's
        aligned WCS solution). With ``frame_source="positions"`` their second differences,
        (S_t - 2 S_{t-1} + S_{t-2}) / dt (periods of equal length assumed), feed the control
        frame."""
        self._snap_now.update({int(k): np.asarray(x, dtype=float) for k, x in zip(idx, pos)})

    def end_period(self) -> None:
        """After the update: feed this period's velocity changes (``frame_source``) to the
        control-frame fit (module doc)."""
        pend, self._pending = self._pending, None
        snap, self._snap_now = self._snap_now, {}
        self._snaps.append(snap)
        if pend is None:
            return
        n0, v0, du, use = pend
        if self.cfg.frame_source == "velocity":
            ks = np.flatnonzero(use[:n0])
            if len(ks) >= 3:
                self.frame.add((self.v[:n0] - v0)[ks], du[ks])
            return
        if len(self._snaps) < 3 or self._dt_last <= 0:
            return
        s2, s1, s0 = self._snaps[-3], self._snaps[-2], self._snaps[-1]
        ks = [k for k in s0 if k in s1 and k in s2 and k < n0 and use[k]]
        if len(ks) >= 3:
            dv = np.array([(s0[k] - 2 * s1[k] + s2[k]) / self._dt_last for k in ks])
            self.frame.add(dv, du[ks])

    def positions(self) -> dict[int, np.ndarray]:
        return {i: self.p[k].copy() for i, k in self.index.items()}


def graph_from_ranges(ranges: Sequence[tuple[int, int, float]]) -> tuple[list[int], RangeGraph]:
    """Local range graph over the ids present in ``ranges`` (sorted ids)."""
    ids = sorted({int(i) for i, _, _ in ranges} | {int(j) for _, j, _ in ranges})
    pos = {u: k for k, u in enumerate(ids)}
    g = RangeGraph.from_pairs(len(ids), [(pos[int(i)], pos[int(j)], d) for i, j, d in ranges])
    return ids, g


def init_new_nodes(state: CVState, ids: list[int], g: RangeGraph,
                   realise, min_component: int) -> None:
    """Add untracked ids: realise their component (``realise(subgraph) -> (k,3)``) and align
    it onto the component's already-tracked nodes (>= 4 needed, else placed as realised)."""
    for comp in g.components(min_component):
        new = [k for k in comp if ids[k] not in state.index]
        if not new:
            continue
        X = realise(g.induced(comp))
        known = [r for r, k in enumerate(comp) if ids[k] in state.index]
        if len(known) >= 4:
            dst = np.array([state.p[state.index[ids[comp[r]]]] for r in known])
            Q, t = procrustes_o3(X[known], dst)
            X = X @ Q.T + t
        for r, k in enumerate(comp):
            if ids[k] not in state.index:
                state.add(ids[k], X[r])


def _mdsmap_smacof(g: RangeGraph) -> np.ndarray:
    X, _ = smacof(mds_map(g.n, g.edges, g.d_m), g.edges, g.d_m)
    return X


def _mdsmap(g: RangeGraph) -> np.ndarray:
    return mds_map(g.n, g.edges, g.d_m)


INITS = {"mdsmap": _mdsmap, "mdsmap+smacof": _mdsmap_smacof}


class EKFTracker:
    """Range-only EKF. ``step`` once per period; positions in the tracker's frame."""

    def __init__(self, cfg: KfConfig = KfConfig()):
        if cfg.init not in INITS:
            raise ValueError(f"unknown EKF init {cfg.init!r} ({', '.join(INITS)})")
        self.cfg = cfg
        self.state = CVState(cfg)

    def step(self, ranges: Sequence[tuple[int, int, float]], t_s: float,
             controls: Mapping[int, np.ndarray] | None = None) -> dict[int, np.ndarray]:
        """One period: predict (with ``controls``, {id: world acceleration m/s^2}, if given),
        add new ids, update with the period's ranges (id_i, id_j, d_m)."""
        st = self.state
        st.predict(t_s, controls)
        ids, g = graph_from_ranges(ranges)
        init_new_nodes(st, ids, g, INITS[self.cfg.init], self.cfg.min_component)
        keep = [e for e in range(g.m) if ids[g.edges[e, 0]] in st.index and ids[g.edges[e, 1]] in st.index]
        if keep:
            a = np.array([st.index[ids[g.edges[e, 0]]] for e in keep])
            b = np.array([st.index[ids[g.edges[e, 1]]] for e in keep])
            self._update(a, b, g.d_m[keep])
        st.end_period()
        return st.positions()

    def _update(self, a: np.ndarray, b: np.ndarray, d: np.ndarray) -> None:
        st, cfg = self.state, self.cfg
        n = st.n
        x_pred = st.mean()
        x = x_pred.copy()
        r2 = cfg.range_sigma_m ** 2
        for _ in range(max(cfg.iekf_iters, 1)):
            p = x[:3 * n].reshape(n, 3)
            diff = p[a] - p[b]
            h = np.linalg.norm(diff, axis=1)
            ok = h > 1e-6
            u = np.where(ok[:, None], diff / np.maximum(h, 1e-6)[:, None], 0.0)
            m = len(a)
            # H = [Hp, 0]: a range sees positions only, so the products skip the velocity
            # columns of H, whose terms are exact zeros
            Hp = np.zeros((m, 3 * n))
            rows = np.arange(m)
            for c in range(3):
                Hp[rows, 3 * a + c] = u[:, c]
                Hp[rows, 3 * b + c] = -u[:, c]
            # IEKF: innovation relative to the prediction, linearised at x
            innov = d - h - Hp @ (x_pred - x)[:3 * n]
            HP = Hp @ st.P[:3 * n]                                    # H P_bar
            S = HP[:, :3 * n] @ Hp.T + r2 * np.eye(m)
            use = ok.copy()
            if cfg.gate:
                use &= innov ** 2 <= CHI2_1_99 * np.diag(S)
            if not use.any():
                return
            Hu, Su, iu = Hp[use], S[np.ix_(use, use)], innov[use]
            K = np.linalg.solve(Su, HP[use]).T
            x = x_pred + K @ iu
        IKH = np.eye(6 * n)
        IKH[:, :3 * n] -= K @ Hu
        st.P = IKH @ st.P @ IKH.T + r2 * K @ K.T
        st.set_mean(x)


def ekf_static(g: RangeGraph, cfg: KfConfig = KfConfig(iekf_iters=5)) -> np.ndarray:
    """The EKF baseline on one snapshot (static benchmark): initialise from MDS-MAP (no
    SMACOF: the EKF update is the refinement) and apply one (iterated) update with all ranges."""
    tr = EKFTracker(cfg)
    st = tr.state
    X0 = mds_map(g.n, g.edges, g.d_m)
    for k in range(g.n):
        st.add(k, X0[k])
    st.t_s = 0.0
    tr._update(g.edges[:, 0], g.edges[:, 1], g.d_m)
    return st.p.copy()
