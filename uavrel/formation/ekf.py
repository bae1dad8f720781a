"""EKF baseline: range-only formation tracking with the constant-velocity model of the
2018 paper's Definition 1 (BASELINES.md 5).

State: positions of all tracked nodes, then their velocities, X = [p_1..p_n, v_1..v_n]
(metres, m/s), in the tracker's own frame (anchor-free: the frame is whatever the first
realisation gave, carried forward by the prediction). Prediction with A = [[I, dt I], [0, I]]
and discrete white-acceleration noise Q = sigma_a^2 g g^T per axis, g = [dt^2/2, dt] (the
gain of Definition 1's B; ``noise_gain="midpoint"``, the default) or g = [dt^2, dt]
(``"euler"``: a motion integrated velocity first, p += (v + a dt) dt, as the tracking
benchmark's generator does; the benchmark uses it for both filters). sigma_a is a parameter. The
paper's control input B u (accelerations from the autopilot) is not used: accelerations
in the world frame cannot be applied in an anchor-free estimate's frame without knowing
how that frame is rotated, so u enters as process noise.

Update: all ranges of the period stacked, h_ij = ||p_i - p_j||, linearised at the
prediction (optionally re-linearised: IEKF), Joseph-form covariance. BASELINES.md suggests
a chi-square(1) gate at 99 % on each range's innovation; it is available (``gate``) but off
by default: on the tracking benchmark (R = 45, sigma = 5) the gated 3-pass IEKF averaged
32 m against 11.7 m ungated, since it rejects the ranges of a UAV whose prediction is off. Gauge directions (global translation, rotation,
reflection) are unobservable; evaluation aligns per period (BASELINES.md 5, option c).

A new node is initialised from MDS-MAP + SMACOF of its connected component, aligned to the
tracked nodes of that component (or, at the start, to nothing).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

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

    def predict(self, t_s: float) -> None:
        """Eqs. 12-13 (corrected: P <- A P A^T + Q)."""
        if self.t_s is None:
            self.t_s = t_s
            return
        dt = max(t_s - self.t_s, 0.0)
        self.t_s = t_s
        n = self.n
        if n == 0 or dt == 0.0:
            return
        self.p = self.p + dt * self.v
        I = np.eye(3 * n)
        A = np.block([[I, dt * I], [np.zeros_like(I), I]])
        q = self.cfg.sigma_a_mps2 ** 2
        g = dt ** 2 / 2 if self.cfg.noise_gain == "midpoint" else dt ** 2
        Q = np.block([[q * g * g * I, q * g * dt * I], [q * g * dt * I, q * dt ** 2 * I]])
        self.P = A @ self.P @ A.T + Q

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


class EKFTracker:
    """Range-only EKF. ``step`` once per period; positions in the tracker's frame."""

    def __init__(self, cfg: KfConfig = KfConfig()):
        self.cfg = cfg
        self.state = CVState(cfg)

    def step(self, ranges: Sequence[tuple[int, int, float]], t_s: float) -> dict[int, np.ndarray]:
        st = self.state
        st.predict(t_s)
        ids, g = graph_from_ranges(ranges)
        init_new_nodes(st, ids, g, _mdsmap_smacof, self.cfg.min_component)
        keep = [e for e in range(g.m) if ids[g.edges[e, 0]] in st.index and ids[g.edges[e, 1]] in st.index]
        if keep:
            a = np.array([st.index[ids[g.edges[e, 0]]] for e in keep])
            b = np.array([st.index[ids[g.edges[e, 1]]] for e in keep])
            self._update(a, b, g.d_m[keep])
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
            H = np.zeros((m, 6 * n))
            rows = np.arange(m)
            for c in range(3):
                H[rows, 3 * a + c] = u[:, c]
                H[rows, 3 * b + c] = -u[:, c]
            # IEKF: innovation relative to the prediction, linearised at x
            innov = d - h - H @ (x_pred - x)
            S = H @ st.P @ H.T + r2 * np.eye(m)
            use = ok.copy()
            if cfg.gate:
                use &= innov ** 2 <= CHI2_1_99 * np.diag(S)
            if not use.any():
                return
            Hu, Su, iu = H[use], S[np.ix_(use, use)], innov[use]
            K = np.linalg.solve(Su, Hu @ st.P).T
            x = x_pred + K @ iu
        IKH = np.eye(6 * n) - K @ Hu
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
