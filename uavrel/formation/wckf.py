"""WCKF: weighted-component Kalman filter (2018 paper section V, eqs. 12-20).

Per period: predict with the constant-velocity model (eq. 12 and eq. 13 as corrected in
DESIGN.md: P <- A P A^T + Q); run WCS on every connected component of the period's range
graph; rotate the WCS solution into the filter's frame; turn the stitched components into
relative-position observations p_i - p_j (eq. 14), aggregated per measured edge (eqs.
15-16); Kalman update (eqs. 17-19, and eq. 20 with the predicted covariance).

These defaults are the benchmarks' ``wckf+refined``; the paper's form (``wckf``) is
``bench.paper_wckf_config``: ``observe="components"`` and none of the additions below.

Choices the paper leaves open (ours, stated here):
- Frame. A WCS solution has an arbitrary rigid gauge (and reflection). WCS is warm-started
  from the predicted positions and then aligned onto them by the best O(3) transform, which
  also rotates every component rotation R_k, so the observations live in the filter frame.
  With ``wcs_restart`` the WCS is also run from its AAAP start and the lower-energy solution
  (eq. 9) is kept, so a drifted prediction cannot trap it.
- Observed solution (``observe``). "refined" (default): the WCS solution after its final
  SMACOF on all measured ranges (what ``wcs()`` returns), aligned onto the prediction; every
  pair a component offers gives z_ij = p_i - p_j of that solution, and the component
  rotations R_k are refitted (Procrustes of q onto p) to it. "components": the paper's
  literal eq. 15, z_ij = weighted mean of R_k (q_i - q_j) over the components, from the
  stitched (unrefined) solution. Measured (one run, 100 slots, seed 2018): R = 55, sigma = 1:
  1.29 m refined / 1.39 m components (ARAP 1.33 m); R = 45, sigma = 5: 9.75 / 9.58 m
  (ARAP 9.92 m); the old code (components, no refit, per-kind noise) 1.59 / 10.00 m.
- Observation noise. Eq. 16 with a variance per stitched term instead of one Sigma_p and
  one Sigma_c: the term's squared residual per axis against the observed solution (how
  much that component disagrees with it), floored at range_sigma^2 (a relative position is
  never known better than its range).
- Along the edge, the range (``along_range``, ours; the paper's Sigma_p, Sigma_c are
  diagonal). Every stitched pair is a measured edge, and along the edge direction u the UWB
  range d_ij measures p_i - p_j directly, independently of every other edge, with the known
  variance range_sigma^2. Across the edge only the components' geometry says anything, and
  that information comes from one realisation of the same ranges. So the aggregated z_ij
  keeps the snapshot's direction and takes the measured length, z_ij = d_ij u, with the
  3x3 variance range_sigma^2 u u^T + Sigma_ij (I - u u^T) (Sigma_ij of eq. 16); the adaptive
  scale below applies only to the across part. Along u this is the range update of the EKF,
  linearised at the WCS solution instead of the prediction.
- Shared realisation (``edge_dof``, ours). The E_c aggregated observations of a component
  of n_c nodes are treated as independent (eq. 16) but carry at most 3 n_c numbers of one
  realisation: if each node of the snapshot is off by an independent error of variance s^2,
  the E_c independent edge terms of variance 2 s^2 give the information L / (2 s^2) (L the
  graph Laplacian), whose mean eigenvalue exceeds the true 1 / s^2 by E_c / (n_c - 1). The
  eq. 16 variances are multiplied by that factor (mean degree / 2, about 3-9 here).
- Noise scale (``adaptive_noise``, ours). Even so the snapshot errors are not those of
  eq. 16 (with a fixed x30 inflation of Sigma_ij the R = 45, sigma = 5 error dropped from
  9.6 to 7.9 m in an older version), so the scale c of Q_t (of its across part) is
  estimated each period by moment matching of the innovation nu = z - H mu_bar,
  E[nu^T nu] = tr(H P_bar H^T) + c tr(Q_t), clipped to [1, 1000] and smoothed
  (exponential, ``noise_ema``).
- Why the earlier WCKF lost to ARAP at R = 55, sigma = 1 (1.29 against 1.26 m, seed 2018):
  there the WCS snapshot is the maximum-likelihood realisation and reaches the Cramer-Rao
  bound of the ranges (94 % of the error mass is on rigid nodes of degree >= 7, median
  0.9 m), while this generator's motion makes the constant-velocity prediction 4.5 m off
  per slot even from the true past states (generate.py), so an ideal fusion gains only a
  few per cent; the isotropic, edge-independent eq. 16 noise made the filter too sure of
  the snapshot's across-edge geometry and, after a misplaced snapshot, too sure of a
  prediction its velocity had inherited (the adaptive scale then rose to ~100 and the filter
  followed a bad prediction: seed 2018 run 0 slots 17 and 27, 4.1 and 7.9 m against a 1.3
  and 1.2 m snapshot). Measured on tuning seed 99 (runs 0 and 1, 100 slots, Table III
  average error, m): R55 s1 old 1.277 / 1.245, along_range 1.163 (run 1), + edge_dof (the
  default) 1.145 (run 1), ARAP 1.348 / 1.260; R55 s5 old 5.04 / 4.85, default 4.78 (run 1),
  ARAP 5.81 / 5.60; R45 s1 (run 0) old 3.55, default 3.33, ARAP 4.50; R45 s5 (run 0) old
  7.81, default 8.15 (worse), ARAP 10.35, EKF 8.93.
- Measured with these defaults in the fast regime (``uavrel formation bench tracking --runs 5
  --regime fast``, seed 2018, 100 slots; "ARAP" there is today's ``arap+smacof``; Table III average error, m, WCKF / ARAP / EKF / SDP, improvement over the best
  baseline; slots 50-100 in brackets): R55 s1 1.19 / 1.26 / 2.44 / 1.45, +5.7 % (+5.5 %);
  R55 s5 4.72 / 5.47 / 5.82 / 7.80, +13.6 % (+14.8 %); R45 s1 3.69 / 4.66 / 24.95 / 5.21,
  +20.8 % (+26.9 %); R45 s5 8.08 / 10.34 / 11.48 / 16.09, +21.9 % (+24.6 %). Before these
  changes: -1.8, +11.8, +17.7, +24.7 % (R45 s5 was better before: 7.78 m, as on seed 99).
  The paper reports 21.6-35.9 % (28-48 %); its filter knows the controls (below).
- Control input (``step(..., controls=)``, ekf module doc). With the benchmark's known
  accelerations both filters predict manoeuvres (the prediction from the true past states
  improves from 4.4 to 0.8 m); the WCS solution is then aligned onto A mu, not A mu + B u: a
  control applied with a slightly wrong world-to-filter rotation displaces the predicted
  nodes along the inward wall accelerations, i.e. rotates the predicted formation, and
  aligning onto that would rotate the filter frame by the same error each period (measured:
  the frame error grew from 17 to 70 deg in 15 periods; 12 deg steady with A mu). The
  frame is learnt from second differences of these aligned WCS solutions, not from the
  filter's velocities (which echo the control the filter applied itself). Measured on seed
  99 run 0 (m; WCKF / EKF, both with controls; ARAP): R55 s1 1.16 / 1.32 / 1.35, R55 s5 4.59 /
  4.50 / 5.81 (EKF better: with a good prediction on a dense graph the EKF's exact range
  model wins), and, before along_range and edge_dof, R45 s1 3.15 / 16.7 / 4.50, R45 s5
  7.39 / 7.80 / 10.35. Off by default in the benchmark (``--controls``; the earlier
  benchmarks had no controls either); the swarm's tracker has no controls.
- Gating (not in the paper, off by default): an aggregated edge observation whose
  innovation exceeds the chi-square(3) 99 % bound is dropped (``gate``). Measured: on a
  noiseless complete graph with 30 UAVs the gated filter lost UAVs after sharp turns (mean
  error 50 m over 40 slots against 0.00 m without the gate), because the edges of exactly
  the UAV whose prediction is off get rejected.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import numpy as np

from uavrel.formation.align import align, procrustes_o3
from uavrel.formation.arap import refine
from uavrel.formation.ekf import CVState, KfConfig, graph_from_ranges, init_new_nodes
from uavrel.formation.rangegraph import RangeGraph
from uavrel.formation.wcs import WcsConfig, wcs, wcs_components
from uavrel.formation.stitch import StitchConfig, prepare, stitch

CHI2_3_99 = 11.345


@dataclass(frozen=True)
class WckfConfig:
    kf: KfConfig = field(default_factory=KfConfig)
    wcs: WcsConfig = field(default_factory=lambda: WcsConfig(stitch=StitchConfig(init="mdsmap", max_iter=40)))
    wcs_restart: bool = True
    gate: bool = False            # measured harmful: it drops the edges of a node whose prediction
                                  # went wrong, so that node is never corrected (see module doc)
    observe: str = "refined"      # "refined" | "components" (see module doc)
    adaptive_noise: bool = True   # innovation moment matching of the scale of Q_t
    noise_ema: float = 0.5        # weight of the previous scale in the smoothing
    noise_scale_max: float = 1000.0
    noise_scale_min: float = 1.0
    fading: bool = False          # innovation-based fading factor on P_bar instead (see doc)
    maneuver: bool = False        # per-node covariance inflation when a node left its prediction
    maneuver_chi2: float = 11.345  # chi-square(3) 99 % bound of that test
    fading_max: float = 100.0
    along_range: bool = True      # the range measures p_i - p_j along the edge (module doc)
    edge_dof: bool = True         # eq. 16 variance x E_c / (n_c - 1): edges share 3 n_c numbers


@dataclass(frozen=True)
class EdgeObservations:
    a: np.ndarray          # (e,) state index of i
    b: np.ndarray          # (e,) state index of j
    z: np.ndarray          # (e, 3) aggregated p_i - p_j (eq. 15), filter frame
    var: np.ndarray        # (e,) per-axis variance of the aggregate (eq. 16, isotropic)
    u: np.ndarray | None = None          # (e, 3) unit edge directions (``along_range``)
    var_along: np.ndarray | None = None  # (e,) variance along u: the range's own


def along_range(o: EdgeObservations, d: np.ndarray, range_var: float) -> EdgeObservations:
    """Split each aggregated p_i - p_j into the component along the edge, which is what the
    UWB range d_ij itself measures, and the two across it, which only the components'
    geometry supplies (module doc, ``along_range``): z_ij -> d_ij u + (I - u u^T) z_ij with
    u = z_ij / |z_ij|, variance range_var along u and the eq. 16 variance across."""
    nrm = np.linalg.norm(o.z, axis=1)
    ok = nrm > 1e-9
    u = np.where(ok[:, None], o.z / np.maximum(nrm, 1e-9)[:, None], 0.0)
    z = np.where(ok[:, None], o.z + (d - nrm)[:, None] * u, o.z)
    return EdgeObservations(o.a, o.b, z, o.var, u, np.where(ok, range_var, o.var))


def aggregate_edges(comps, R: np.ndarray, r2: np.ndarray, range_var: float,
                    to_state: np.ndarray, positions: np.ndarray | None = None) -> EdgeObservations:
    """Eqs. 15-16: fuse every component's view of each pair (i, j) into one observation.

    ``R`` (K,3,3) are component rotations already in the filter frame, ``r2`` (T,) the
    squared residual of every stitched term (the per-term variance is r2/3 per axis,
    floored at ``range_var``), ``to_state`` maps component-graph node -> state index. With
    ``positions`` (the observed solution, filter frame) z_ij is p_i - p_j of it; otherwise
    the weighted mean of R_k (q_i - q_j) (eq. 15).
    """
    if not comps:
        return EdgeObservations(np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), np.zeros(0))
    ga = np.concatenate([c.nodes[c.pairs[:, 0]] for c in comps])
    gb = np.concatenate([c.nodes[c.pairs[:, 1]] for c in comps])
    vec = np.concatenate([(c.coords[c.pairs[:, 0]] - c.coords[c.pairs[:, 1]]) @ R[k].T
                          for k, c in enumerate(comps)])
    w = np.concatenate([np.full(len(c.pairs), c.weight) for c in comps])
    s2 = np.maximum(np.asarray(r2, dtype=float) / 3.0, range_var)
    flip = ga > gb
    lo, hi = np.where(flip, gb, ga), np.where(flip, ga, gb)
    vec = np.where(flip[:, None], -vec, vec)
    keys, inv = np.unique(np.stack([lo, hi], axis=1), axis=0, return_inverse=True)
    inv = inv.ravel()
    E = len(keys)
    wsum = np.bincount(inv, weights=w, minlength=E)
    var = np.bincount(inv, weights=w ** 2 * s2, minlength=E) / wsum ** 2            # eq. 16
    if positions is not None:
        z = positions[keys[:, 0]] - positions[keys[:, 1]]
    else:
        z = np.stack([np.bincount(inv, weights=w * vec[:, c], minlength=E) for c in range(3)],
                     axis=1) / wsum[:, None]                                         # eq. 15
    return EdgeObservations(to_state[keys[:, 0]], to_state[keys[:, 1]], z, var)


class WCKFTracker:
    """Online WCKF. Call ``step(ranges, t_s)`` once per period with that period's ranges
    as (id_i, id_j, d_m) triples; it returns {id: position (3,)} in the tracker's frame
    (anchor-free; align to any reference with ``align.procrustes_o3``)."""

    def __init__(self, cfg: WckfConfig = WckfConfig()):
        if cfg.along_range and (cfg.gate or cfg.fading):
            raise ValueError("gate and fading work on the isotropic eq. 16 noise: set along_range=False")
        self.cfg = cfg
        self.state = CVState(replace(cfg.kf, frame_source="positions"))
        self.last_wcs_iterations = 0
        self.noise_scale = 1.0       # smoothed scale of Q_t (adaptive_noise)
        self.fading_factor = 1.0     # last fading factor (fading)
        self.maneuvers = 0           # node-periods flagged by the manoeuvre test
        self._dt: float | None = None
        self._deviation: list[tuple[np.ndarray, np.ndarray]] = []

    def _realise(self, g: RangeGraph) -> np.ndarray:
        return wcs(g, self.cfg.wcs).positions

    def step(self, ranges: Sequence[tuple[int, int, float]], t_s: float,
             controls: Mapping[int, np.ndarray] | None = None) -> dict[int, np.ndarray]:
        """One period: predict (eq. 12 with ``controls``, {id: world acceleration m/s^2}, if
        given), realise and observe every component by WCS, update (eqs. 17-20)."""
        st, cfg = self.state, self.cfg
        self._dt = None if st.t_s is None else t_s - st.t_s
        st.predict(t_s, controls)
        ids, g = graph_from_ranges(ranges)
        init_new_nodes(st, ids, g, self._realise, cfg.kf.min_component)
        self._deviation: list[tuple[np.ndarray, np.ndarray]] = []
        obs = [self._observe(ids, g, comp) for comp in g.components(cfg.kf.min_component)]
        if cfg.edge_dof:
            obs = [None if o is None else replace(
                o, var=o.var * max(len(o.a) / max(len(np.unique(np.r_[o.a, o.b])) - 1, 1), 1.0))
                   for o in obs]
        obs = [o for o in obs if o is not None and len(o.a)]
        if cfg.maneuver and self._deviation and obs:
            self._inflate_maneuvering(obs)
        if obs:
            aniso = all(o.u is not None for o in obs)
            self._update(EdgeObservations(np.concatenate([o.a for o in obs]),
                                          np.concatenate([o.b for o in obs]),
                                          np.concatenate([o.z for o in obs]),
                                          np.concatenate([o.var for o in obs]),
                                          np.concatenate([o.u for o in obs]) if aniso else None,
                                          np.concatenate([o.var_along for o in obs]) if aniso else None))
        st.end_period()
        return st.positions()

    def _observe(self, ids: list[int], g: RangeGraph, comp: np.ndarray) -> EdgeObservations | None:
        st, cfg = self.state, self.cfg
        sub = g.induced(comp)
        to_state = np.array([st.index[ids[k]] for k in comp])
        pred = st.p[to_state]
        comps, _, _ = wcs_components(sub, cfg.wcs)
        system = prepare(sub.n, comps)
        res = stitch(sub.n, comps, cfg.wcs.stitch, sub, init=pred, system=system)
        if cfg.wcs_restart:
            alt = stitch(sub.n, comps, cfg.wcs.stitch, sub, system=system)
            if alt.energy < res.energy:
                res = alt
        self.last_wcs_iterations = res.iterations
        if cfg.observe == "components":
            Q, _ = procrustes_o3(res.positions, pred)
            return aggregate_edges(comps, Q[None] @ res.rotations, res.term_residual2,
                                   cfg.kf.range_sigma_m ** 2, to_state)
        if cfg.observe != "refined":
            raise ValueError(f"unknown observe mode {cfg.observe!r} (refined, components)")
        res = refine(res, sub, cfg.wcs.refine_iters, cfg.wcs.refine_tol)
        gauge = pred
        if st.p_cv is not None:           # align onto A mu, not A mu + B u (module doc, controls)
            full = st.p.copy()
            full[:len(st.p_cv)] = st.p_cv
            gauge = full[to_state]
        P = align(res.positions, gauge)
        self._deviation.append((to_state, P - pred))
        st.record_positions(to_state, P)
        R = np.array([procrustes_o3(c.coords, P[c.nodes])[0] for c in comps])
        r2 = np.concatenate([np.sum(((P[c.nodes[c.pairs[:, 0]]] - P[c.nodes[c.pairs[:, 1]]])
                                     - (c.coords[c.pairs[:, 0]] - c.coords[c.pairs[:, 1]]) @ R[k].T)
                                    ** 2, axis=1) for k, c in enumerate(comps)])
        o = aggregate_edges(comps, R, r2, cfg.kf.range_sigma_m ** 2, to_state, positions=P)
        if cfg.along_range and len(o.a):
            # every stitched pair is a measured edge (patch spokes, LMCC pairs, guards)
            meas = {(int(to_state[i]), int(to_state[j])): dij for (i, j), dij in zip(sub.edges, sub.d_m)}
            meas.update({(b, a): dij for (a, b), dij in list(meas.items())})
            d = np.array([meas.get((int(a), int(b)), np.nan) for a, b in zip(o.a, o.b)])
            if np.isfinite(d).all():
                o = along_range(o, d, cfg.kf.range_sigma_m ** 2)
        return o

    def _inflate_maneuvering(self, obs: list[EdgeObservations]) -> None:
        """Per-node manoeuvre test (``maneuver``, ours). A node whose realised position (the
        WCS solution aligned onto the prediction) deviates from its prediction by more than
        the predicted *relative* position variance plus the range noise allow (chi-square(3)
        at 99 %) turned or braked harder than the constant-velocity process noise covers.
        The test uses the relative variance (per incident observed edge (i, j), the variance
        of p_i - p_j under P_bar, halved; median over the node's edges), because the absolute
        variances grow without bound along the unobservable gauge. For such a node the
        missing process noise is added to its own blocks of P_bar: q = |d|^2 / 3 - u per axis
        on the position and q / dt^2 on the velocity (its velocity is unknown by as much), so
        the update follows the measurements for that node instead of the prediction; the
        adaptive measurement-noise scale is then estimated after it (otherwise that
        manoeuvre would inflate every edge's noise).

        Off by default: it removed the error spikes of the one run it was diagnosed on (seed
        2018, R = 55, sigma = 1, run 0: 1.41 -> 1.33 m, ARAP 1.33 m) but was worse on every
        setting of the tuning seed 99 (run 0; R55 s1 1.33 against 1.28 m, R55 s5 5.49 / 5.04,
        R45 s1 3.94 / 3.55, R45 s5 9.57 / 7.81): the test cannot tell a node that left its
        prediction from a node the snapshot misplaced, and at sigma = 5 the latter dominate."""
        st, cfg = self.state, self.cfg
        n = st.n
        r2 = cfg.kf.range_sigma_m ** 2
        a = np.concatenate([o.a for o in obs])
        b = np.concatenate([o.b for o in obs])
        P = st.P
        ev = np.zeros(len(a))
        for c in range(3):
            ia, ib = 3 * a + c, 3 * b + c
            ev += P[ia, ia] + P[ib, ib] - 2 * P[ia, ib]
        ev /= 3.0                                     # per-axis variance of p_i - p_j
        inc: dict[int, list[float]] = {}
        for e, (i, j) in enumerate(zip(a.tolist(), b.tolist())):
            inc.setdefault(i, []).append(ev[e]); inc.setdefault(j, []).append(ev[e])
        dt = 1.0 if self._dt is None else max(self._dt, 1e-6)
        for idx, dev in self._deviation:
            d2 = np.sum(dev * dev, axis=1)
            for k, dk in zip(idx.tolist(), d2.tolist()):
                if k not in inc:
                    continue
                u = 0.5 * float(np.median(inc[k]))
                if dk > cfg.maneuver_chi2 * (u + r2):
                    q = dk / 3.0 - u
                    pi = np.arange(3 * k, 3 * k + 3)
                    vi = 3 * n + pi
                    P[pi, pi] += q
                    P[vi, vi] += q / dt ** 2
                    self.maneuvers += 1

    def _update(self, o: EdgeObservations) -> None:
        """Eqs. 17-20: z = H X + v with H rows [.. I .. -I ..] on positions, Q = diag(Sigma_ij).

        Computed in the 3n-dimensional space of the positions, not the 3e-dimensional space of
        the observations (e edges, up to n(n-1)/2): H touches only the positions, so with
        M = H^T Q^-1 H (3n x 3n, Q block-diagonal), S^-1 H = Q^-1 H (I + P_pp M)^-1 (push-through
        identity), K = Y^T H^T Q^-1 with Y = (I + P_pp M)^-1 P_p., K H = [Y^T M, 0] and
        K Q K^T = Y^T M Y, where P is first centred per observed component (``_joseph``). These
        are eqs. 18-20 exactly (Joseph form), with one 3n x 3n solve in place of the 3e x 3e one
        (dense swarm: 90 against about 1300 rows); they differ from the explicit form only by
        round-off (tests/formation/test_trackers.py; ``tools/bench_jsac18_speed.py`` prints the
        largest difference over a whole run)."""
        st, cfg = self.state, self.cfg
        n = st.n
        e = len(o.a)
        x = st.mean()
        xp = x[:3 * n].reshape(n, 3)
        innov = o.z - (xp[o.a] - xp[o.b])                          # (e, 3): z - H x
        P = st.P
        ia = 3 * o.a[:, None] + np.arange(3)[None]                 # (e, 3) position indices
        ib = 3 * o.b[:, None] + np.arange(3)[None]
        # diagonal 3x3 blocks of H P_bar H^T, one per edge
        hph = P[ia[:, :, None], ia[:, None, :]] + P[ib[:, :, None], ib[:, None, :]] \
            - P[ia[:, :, None], ib[:, None, :]] - P[ib[:, :, None], ia[:, None, :]]
        tr_hph = float(np.trace(hph, axis1=1, axis2=2).sum())
        nu2 = float(np.sum(innov * innov))
        if o.u is not None:
            Uo = o.u[:, :, None] * o.u[:, None, :]
            Qa = o.var_along[:, None, None] * Uo                     # along the range: its own variance
            Qp = o.var[:, None, None] * (np.eye(3)[None] - Uo)        # across: eq. 16
            c = 1.0
            if cfg.adaptive_noise:        # scale only the across part: the ranges' noise is known
                c = (nu2 - tr_hph - float(np.trace(Qa, axis1=1, axis2=2).sum())) \
                    / max(float(np.trace(Qp, axis1=1, axis2=2).sum()), 1e-12)
                c = float(np.clip(c, cfg.noise_scale_min, cfg.noise_scale_max))
                self.noise_scale = cfg.noise_ema * self.noise_scale + (1 - cfg.noise_ema) * c
                c = self.noise_scale
            self._joseph(o.a, o.b, innov, np.linalg.inv(Qa + c * Qp))
            return
        Qv = o.var.astype(float)
        if cfg.fading:                  # E[nu^T nu] = lam tr(H P_bar H^T) + tr(Q_t)
            lam = (nu2 - 3.0 * float(Qv.sum())) / max(tr_hph, 1e-12)
            lam = float(np.clip(lam, 1.0, cfg.fading_max))
            self.fading_factor = lam
            st.P = lam * st.P
            hph = lam * hph
        elif cfg.adaptive_noise:          # E[nu^T nu] = tr(H P_bar H^T) + c tr(Q_t)  (module doc)
            c = (nu2 - tr_hph) / max(3.0 * float(Qv.sum()), 1e-12)
            c = float(np.clip(c, cfg.noise_scale_min, cfg.noise_scale_max))
            self.noise_scale = cfg.noise_ema * self.noise_scale + (1 - cfg.noise_ema) * c
            Qv = Qv * self.noise_scale
        a, b = o.a, o.b
        if self.cfg.gate:
            keep = np.ones(e, dtype=bool)
            for k in range(e):
                Sk = hph[k] + Qv[k] * np.eye(3)
                keep[k] = innov[k] @ np.linalg.solve(Sk, innov[k]) <= CHI2_3_99
            if not keep.any():
                return
            a, b, innov, Qv = a[keep], b[keep], innov[keep], Qv[keep]
        self._joseph(a, b, innov, (1.0 / Qv)[:, None, None] * np.eye(3)[None])

    def _joseph(self, a: np.ndarray, b: np.ndarray, innov: np.ndarray, Winv: np.ndarray) -> None:
        """Eqs. 18-20 for edge observations z_k = p_a - p_b with noise blocks Q_k = Winv_k^-1
        (``_update``'s doc: the 3n-dimensional form)."""
        st = self.state
        n = st.n
        P = st.P
        M4 = np.zeros((n, n, 3, 3))
        np.add.at(M4, (a, a), Winv)
        np.add.at(M4, (b, b), Winv)
        np.add.at(M4, (a, b), -Winv)
        np.add.at(M4, (b, a), -Winv)
        M = M4.transpose(0, 2, 1, 3).reshape(3 * n, 3 * n)           # H^T Q^-1 H
        w = np.einsum("kij,kj->ki", Winv, innov)                     # Q^-1 (z - H x), per edge
        g = np.zeros((n, 3))
        np.add.at(g, a, w)
        np.add.at(g, b, -w)                                          # H^T Q^-1 (z - H x)
        # H annihilates a common translation of each observed component (its unobservable
        # gauge, whose variance grows without bound): H = H C with C removing each component's
        # mean position, so P may be replaced by C P C^T in K. Centring first keeps that large
        # variance out of the solve (it would otherwise come back as round-off times it).
        lab = _component_labels(n, a, b)
        Pr = _centre_rows(P[:3 * n], lab)                             # C P, position rows
        Ppp = _centre_rows(Pr[:, :3 * n].T, lab).T                    # C P_pp C^T
        Y = np.linalg.solve(np.eye(3 * n) + Ppp @ M, Pr)             # (3n, 6n)
        st.set_mean(st.mean() + Y.T @ g.ravel())                     # eq. 19 (K = Y^T H^T Q^-1)
        IKH = np.eye(6 * n)
        IKH[:, :3 * n] -= Y.T @ M                                    # I - K H
        st.P = IKH @ P @ IKH.T + Y.T @ M @ Y                         # eq. 20 (Joseph form)


def _component_labels(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected component of every node in the graph of the observed edges (a, b)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    adj = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    return connected_components(adj, directed=False)[1]


def _centre_rows(X: np.ndarray, lab: np.ndarray) -> np.ndarray:
    """X (3n, m) with rows 3k + c (node k, axis c), minus each component's mean row per axis."""
    n = len(lab)
    Xn = X.reshape(n, 3, -1)
    count = np.bincount(lab)
    mean = np.zeros((len(count), 3, Xn.shape[2]))
    np.add.at(mean, lab, Xn)
    mean /= count[:, None, None]
    return (Xn - mean[lab]).reshape(X.shape)
