"""WCKF: weighted-component Kalman filter (2018 paper section V, eqs. 12-20).

Per period: predict with the constant-velocity model (eq. 12 and eq. 13 as corrected in
DESIGN.md: P <- A P A^T + Q); run WCS on every connected component of the period's range
graph; rotate the WCS solution into the filter's frame; turn the stitched components into
relative-position observations p_i - p_j (eq. 14), aggregated per measured edge (eqs.
15-16); Kalman update (eqs. 17-19, and eq. 20 with the predicted covariance).

Choices the paper leaves open (ours, stated here):
- Frame. A WCS solution has an arbitrary rigid gauge (and reflection). WCS is warm-started
  from the predicted positions and then aligned onto them by the best O(3) transform, which
  also rotates every component rotation R_k, so the observations live in the filter frame.
  With ``wcs_restart`` the WCS is also run from its AAAP start and the lower-energy solution
  (eq. 9) is kept, so a drifted prediction cannot trap it.
- Observation noise. Sigma_p and Sigma_c (3x3 diagonal) are estimated per period from the
  WCS fit: the mean squared residual per axis of the patch terms and of the LMCC terms,
  floored at range_sigma^2 (a relative position is never known better than its range).
- Gating (not in the paper, off by default): an aggregated edge observation whose
  innovation exceeds the chi-square(3) 99 % bound is dropped (``gate``). Measured: on a
  noiseless complete graph with 30 UAVs the gated filter lost UAVs after sharp turns (mean
  error 50 m over 40 slots against 0.00 m without the gate), because the edges of exactly
  the UAV whose prediction is off get rejected.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from uavrel.formation.align import procrustes_o3
from uavrel.formation.ekf import CVState, KfConfig, graph_from_ranges, init_new_nodes
from uavrel.formation.rangegraph import RangeGraph
from uavrel.formation.wcs import WcsConfig, wcs, wcs_components
from uavrel.formation.stitch import stitch

CHI2_3_99 = 11.345


@dataclass(frozen=True)
class WckfConfig:
    kf: KfConfig = field(default_factory=KfConfig)
    wcs: WcsConfig = field(default_factory=WcsConfig)
    wcs_restart: bool = True
    gate: bool = False            # measured harmful: it drops the edges of a node whose prediction
                                  # went wrong, so that node is never corrected (see module doc)


@dataclass(frozen=True)
class EdgeObservations:
    a: np.ndarray          # (e,) state index of i
    b: np.ndarray          # (e,) state index of j
    z: np.ndarray          # (e, 3) aggregated p_i - p_j (eq. 15), filter frame
    var: np.ndarray        # (e,) per-axis variance of the aggregate (eq. 16, isotropic)


def aggregate_edges(comps, R: np.ndarray, r2: np.ndarray, range_var: float,
                    to_state: np.ndarray) -> EdgeObservations:
    """Eqs. 15-16: fuse every component's view of each pair (i, j) into one observation.

    ``R`` (K,3,3) are component rotations already in the filter frame, ``r2`` the stitch
    residuals per term (for Sigma_p, Sigma_c), ``to_state`` maps component-graph node ->
    state index.
    """
    kinds = np.concatenate([[c.kind] * len(c.pairs) for c in comps]) if comps else np.zeros(0)
    lm = kinds == "lmcc"
    var_c = max(float(np.mean(r2[lm])) / 3 if lm.any() else range_var, range_var)
    var_p = max(float(np.mean(r2[~lm])) / 3 if (~lm).any() else range_var, range_var)
    acc: dict[tuple[int, int], list] = {}
    for k, c in enumerate(comps):
        la, lb = c.pairs[:, 0], c.pairs[:, 1]
        vec = (c.coords[la] - c.coords[lb]) @ R[k].T
        s2 = var_c if c.kind == "lmcc" else var_p
        for i, j, o in zip(c.nodes[la], c.nodes[lb], vec):
            key, sgn = ((i, j), 1.0) if i < j else ((j, i), -1.0)
            e = acc.setdefault(key, [np.zeros(3), 0.0, 0.0])
            e[0] += c.weight * sgn * o
            e[1] += c.weight
            e[2] += c.weight ** 2 * s2
    keys = sorted(acc)
    a = np.array([to_state[i] for i, _ in keys], dtype=int)
    b = np.array([to_state[j] for _, j in keys], dtype=int)
    z = np.array([acc[k][0] / acc[k][1] for k in keys]).reshape(-1, 3)
    var = np.array([acc[k][2] / acc[k][1] ** 2 for k in keys])
    return EdgeObservations(a, b, z, var)


class WCKFTracker:
    """Online WCKF. Call ``step(ranges, t_s)`` once per period with that period's ranges
    as (id_i, id_j, d_m) triples; it returns {id: position (3,)} in the tracker's frame
    (anchor-free; align to any reference with ``align.procrustes_o3``)."""

    def __init__(self, cfg: WckfConfig = WckfConfig()):
        self.cfg = cfg
        self.state = CVState(cfg.kf)
        self.last_wcs_iterations = 0

    def _realise(self, g: RangeGraph) -> np.ndarray:
        return wcs(g, self.cfg.wcs).positions

    def step(self, ranges: Sequence[tuple[int, int, float]], t_s: float) -> dict[int, np.ndarray]:
        st, cfg = self.state, self.cfg
        st.predict(t_s)
        ids, g = graph_from_ranges(ranges)
        init_new_nodes(st, ids, g, self._realise, cfg.kf.min_component)
        obs = [self._observe(ids, g, comp) for comp in g.components(cfg.kf.min_component)]
        obs = [o for o in obs if o is not None and len(o.a)]
        if obs:
            self._update(EdgeObservations(np.concatenate([o.a for o in obs]),
                                          np.concatenate([o.b for o in obs]),
                                          np.concatenate([o.z for o in obs]),
                                          np.concatenate([o.var for o in obs])))
        return st.positions()

    def _observe(self, ids: list[int], g: RangeGraph, comp: np.ndarray) -> EdgeObservations | None:
        st, cfg = self.state, self.cfg
        sub = g.induced(comp)
        to_state = np.array([st.index[ids[k]] for k in comp])
        pred = st.p[to_state]
        comps, _, _ = wcs_components(sub, cfg.wcs)
        res = stitch(sub.n, comps, cfg.wcs.stitch, sub, init=pred)
        if cfg.wcs_restart:
            alt = stitch(sub.n, comps, cfg.wcs.stitch, sub)
            if alt.energy < res.energy:
                res = alt
        self.last_wcs_iterations = res.iterations
        Q, _ = procrustes_o3(res.positions, pred)
        R = Q[None] @ res.rotations
        return aggregate_edges(comps, R, res.term_residual2, cfg.kf.range_sigma_m ** 2, to_state)

    def _update(self, o: EdgeObservations) -> None:
        """Eqs. 17-20: z = H X + v with H rows [.. I .. -I ..] on positions, Q = diag(Sigma_ij)."""
        st = self.state
        n = st.n
        e = len(o.a)
        H = np.zeros((3 * e, 6 * n))
        for c in range(3):
            H[3 * np.arange(e) + c, 3 * o.a + c] = 1.0
            H[3 * np.arange(e) + c, 3 * o.b + c] = -1.0
        x = st.mean()
        innov = o.z.ravel() - H @ x
        Qv = np.repeat(o.var, 3)
        S = H @ st.P @ H.T + np.diag(Qv)
        if self.cfg.gate:
            keep = np.ones(e, dtype=bool)
            for k in range(e):
                blk = slice(3 * k, 3 * k + 3)
                nu = innov[blk]
                keep[k] = nu @ np.linalg.solve(S[blk, blk], nu) <= CHI2_3_99
            rows = np.repeat(keep, 3)
            if not rows.any():
                return
            H, innov, Qv, S = H[rows], innov[rows], Qv[rows], S[np.ix_(rows, rows)]
        K = np.linalg.solve(S, H @ st.P).T                  # eq. 18 (S symmetric)
        st.set_mean(x + K @ innov)                          # eq. 19
        IKH = np.eye(6 * n) - K @ H
        st.P = IKH @ st.P @ IKH.T + (K * Qv) @ K.T          # eq. 20 (Joseph form of (I-KH) P_bar)
