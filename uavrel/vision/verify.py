"""Matching and geometric verification of two feature sets (OpenCV).

Returns the pose of camera j in camera i's frame: rotation R_ci_cj and the unit
direction from camera i's centre to camera j's, in camera i's frame — or ``None``
when the verification cannot trust a pose (paper III-B.3, eq. 3: an edge only from
enough verified common features).

Pipeline (as mature monocular SLAM initialisers do, e.g. ORB-SLAM):

1. brute-force Hamming matching with Lowe's ratio test, a mutual (cross) check and a
   Hamming ceiling;
2. in parallel an essential matrix (5-point, robust) and a homography, hypothesised
   from the distinctive matches only (Lowe ratio < ``ransac_pool_ratio``, a capped
   RANSAC) and scored over all matches with ORB-SLAM's truncated chi-square score;
   the homography is chosen when S_H / (S_H + S_E) > 0.45 (near-planar view, or
   little parallax). A pair this pass cannot verify is retried once with hypotheses
   from all matches;
3. the chosen model's pose with a cheirality check (points in front of both cameras);
   for a homography, the decomposition whose triangulated points pass it best, with
   the two-fold planar ambiguity resolved against the E pose. With up-vector hints
   (each UAV's IMU attitude), decompositions that do not map one camera's up onto the
   other's are dropped before their cheirality checks, and E and H poses within
   0.5 deg of each other are refined once;
4. rejection of poses it cannot trust: too few inliers (``min_inliers``), too small
   an inlier fraction, too little parallax (translation direction undefined), H
   and E both fitting well yet disagreeing about the rotation, or (rendered front
   end) a fit whose rotation sigma exceeds ``max_sigma_rot_deg``;
5. a Gauss–Newton refinement of (R, t̂) on the inliers (Sampson error, the
   first-order reprojection error of eq. 3 with the points eliminated), whose
   covariance gives the edge's sigmas (:func:`pose_sigmas`).

Deterministic: RANSAC is re-seeded before each call and the pair is processed in a
canonical order (by a hash of the two feature sets), so ``estimate(j, i)`` is exactly
the inverse of ``estimate(i, j)`` and every node verifying a pair gets the same edge.
"""

from __future__ import annotations

import logging
import zlib
from dataclasses import dataclass, field

import cv2
import numpy as np

from uavrel.lie import hat, so3_exp, so3_log
from uavrel.sensors.frontend import Features
from uavrel.workmeter import charge

log = logging.getLogger(__name__)

#: Fixed RNG seed for RANSAC so every node that verifies the same pair gets the same edge.
RANSAC_SEED = 12345
#: ORB-SLAM chi-square thresholds (95%) for 1 and 2 degrees of freedom, and the score cap.
_CHI2_1DOF, _CHI2_2DOF = 3.841, 5.991
#: Candidate poses closer than this (deg; directions within 4x this) are refined once.
_DUPLICATE_DEG = 0.5

_METHODS = {"ransac": cv2.RANSAC, "magsac": cv2.USAC_MAGSAC, "lmeds": cv2.LMEDS, "usac_fast": cv2.USAC_FAST,
            "usac_default": cv2.USAC_DEFAULT, "usac_accurate": cv2.USAC_ACCURATE, "usac_prosac": cv2.USAC_PROSAC}


@dataclass(frozen=True)
class RelPoseCam:
    """Pose of camera j in camera i: x_ci = R_ci_cj x_cj + λ t_dir_ci (λ > 0 unknown)."""

    R_ci_cj: np.ndarray
    t_dir_ci: np.ndarray
    inliers: int
    matches: int
    model: str  # "E" or "H"
    #: First-order standard deviations (rad) of the fit, per rotation axis and per direction axis
    #: (:func:`pose_sigmas`); None when not computed.
    sigma_rot_rad: float | None = None
    sigma_dir_rad: float | None = None


@dataclass(frozen=True)
class VerifyParams:
    """Matching and verification settings (the defaults of :class:`RenderedConfig`)."""

    ratio: float = 0.9
    cross_check: bool = False
    max_hamming: int = 80
    ransac_threshold_px: float = 1.0
    ransac_prob: float = 0.999
    ransac_method: str = "usac_fast"
    ransac_pool_ratio: float = 0.8
    ransac_pool_max_iters: int = 200
    homography_ratio: float = 0.45
    min_parallax_deg: float = 0.5
    min_inlier_ratio: float = 0.25
    max_model_disagreement_deg: float = 5.0
    ambiguity_margin: float = 10.0
    max_gravity_error_deg: float = 3.0
    max_sigma_rot_deg: float = 180.0  # off by default (synthetic front end); RenderedConfig: 0.6
    refine: bool = True

    @classmethod
    def from_config(cls, cfg: object) -> "VerifyParams":
        return cls(**{f: getattr(cfg, f) for f in cls.__dataclass_fields__})


@dataclass
class VerifyDebug:
    """Why a pair was accepted or rejected, and the matches (for --save-images pictures)."""

    pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), int))
    inlier_mask: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    score_ratio_h: float = float("nan")
    parallax_deg: float = float("nan")
    reason: str = ""
    candidates: list = field(default_factory=list)
    n_support: int = 0
    ambiguity_z: float = float("nan")


# ----------------------------------------------------------------------------- matching


def _homog(x: np.ndarray) -> np.ndarray:
    """(n, 2) points -> (n, 3) homogeneous, float64 (a tenth of np.column_stack's overhead)."""
    out = np.empty((len(x), 3))
    out[:, :2] = x
    out[:, 2] = 1.0
    return out


#: ±1 per bit (most significant first, as np.unpackbits) of every byte value.
_SIGN_LUT = np.unpackbits(np.arange(256, dtype=np.uint8)[:, None], axis=1).astype(np.float32) * 2.0 - 1.0


def _signs(desc: np.ndarray) -> np.ndarray:
    """Binary descriptors (n, B) uint8 -> (n, 8B) float32 of ±1 per bit (one table lookup per byte)."""
    d = np.ascontiguousarray(desc, dtype=np.uint8)
    return np.take(_SIGN_LUT, d.ravel(), axis=0).reshape(d.shape[0], 8 * d.shape[1])


def match(feat_i: Features, feat_j: Features, ratio: float = 0.9, cross_check: bool = False,
          max_hamming: int = 80) -> np.ndarray:
    """Brute-force Hamming matches i -> j as an (m, 2) index array.

    Lowe's ratio test, a Hamming ceiling, one-to-one (a feature of j keeps only its
    closest i) and, with ``cross_check``, the full mutual-best check (one more pass)."""
    return match_ratios(feat_i, feat_j, ratio, cross_check, max_hamming)[0]


def match_ratios(feat_i: Features, feat_j: Features, ratio: float = 0.9, cross_check: bool = False,
                 max_hamming: int = 80) -> tuple[np.ndarray, np.ndarray]:
    """:func:`match`, plus each match's Lowe ratio d1/d2 (the distinctiveness RANSAC samples by)."""
    empty = (np.zeros((0, 2), dtype=int), np.zeros(0))
    charge("match")
    charge("match_mpair", len(feat_i) * len(feat_j) / 1e6)
    if len(feat_i) < 2 or len(feat_j) < 2:
        return empty
    # Hamming distances of all pairs as one float32 matrix product of the ±1 bit vectors:
    # a·b = 256 - 2 d, exact in float32 (integers far below 2^24, so bit-identical on any BLAS),
    # and about twice as fast as cv2's Hamming kernel, which this OpenCV build runs without
    # POPCNT (cv2.batchDistance / BFMatcher: ~13 ms for 1000 x 1000 on this machine).
    sim = _signs(feat_i.descriptors) @ _signs(feat_j.descriptors).T
    nb = 8 * feat_i.descriptors.shape[1]
    rows = np.arange(len(feat_i))
    t_a = np.argmax(sim, axis=1)  # first index of the closest (ties: smallest j, as batchDistance)
    s1 = sim[rows, t_a].copy()
    if cross_check:
        back = np.argmax(sim, axis=0)
    sim[rows, t_a] = -np.inf
    s2 = sim.max(axis=1)  # second closest (= the first when tied, so a tie fails the ratio test)
    q_a = rows
    d1_a = (nb - s1.astype(np.float64)) * 0.5
    d2_a = (nb - s2.astype(np.float64)) * 0.5
    keep = d1_a <= max_hamming
    if ratio < 1.0:
        keep &= d1_a < ratio * d2_a
    if cross_check:
        keep &= back[t_a] == q_a
    q_a, t_a, d1_a, d2_a = q_a[keep], t_a[keep], d1_a[keep], d2_a[keep]
    # One-to-one: for each j keep the i with the smallest distance (ties: smallest i).
    order = np.lexsort((q_a, d1_a))
    _, first = np.unique(t_a[order], return_index=True)
    sel = np.sort(order[first])
    pairs = np.stack([q_a[sel], t_a[sel]], axis=1).astype(int).reshape(-1, 2)
    return pairs, d1_a[sel] / np.maximum(d2_a[sel], 1e-9)


# ----------------------------------------------------------------------------- scores


def _score_h(H: np.ndarray, p_i: np.ndarray, p_j: np.ndarray, sigma: float) -> tuple[float, np.ndarray]:
    """ORB-SLAM homography score: symmetric transfer error, truncated chi-square (2 dof)."""
    def transfer(Hm, a, b):
        ah = _homog(a) @ Hm.T
        with np.errstate(divide="ignore", invalid="ignore"):
            pr = ah[:, :2] / ah[:, 2:3]
        return np.nan_to_num(np.sum((pr - b) ** 2, axis=1) / sigma**2, nan=1e9, posinf=1e9)

    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return 0.0, np.zeros(len(p_i), bool)
    e1, e2 = transfer(H, p_i, p_j), transfer(Hinv, p_j, p_i)
    ok = (e1 < _CHI2_2DOF) & (e2 < _CHI2_2DOF)
    score = np.sum(np.where(e1 < _CHI2_2DOF, _CHI2_2DOF - e1, 0.0) + np.where(e2 < _CHI2_2DOF, _CHI2_2DOF - e2, 0.0))
    return float(score), ok


def _score_f(F: np.ndarray, p_i: np.ndarray, p_j: np.ndarray, sigma: float) -> tuple[float, np.ndarray]:
    """ORB-SLAM fundamental score: point-to-epipolar-line distances both ways, truncated (1 dof), capped by the 2-dof score."""
    hi = _homog(p_i)
    hj = _homog(p_j)
    l_j = hi @ F.T  # lines in image j
    l_i = hj @ F  # lines in image i
    num = np.sum(hj * l_j, axis=1) ** 2
    e1 = num / np.maximum(l_j[:, 0] ** 2 + l_j[:, 1] ** 2, 1e-12) / sigma**2
    e2 = num / np.maximum(l_i[:, 0] ** 2 + l_i[:, 1] ** 2, 1e-12) / sigma**2
    ok = (e1 < _CHI2_1DOF) & (e2 < _CHI2_1DOF)
    score = np.sum(np.where(e1 < _CHI2_1DOF, _CHI2_2DOF - e1, 0.0) + np.where(e2 < _CHI2_1DOF, _CHI2_2DOF - e2, 0.0))
    return float(score), ok


# ----------------------------------------------------------------------------- geometry


def _triangulate_check(R: np.ndarray, t: np.ndarray, x_i: np.ndarray, x_j: np.ndarray,
                       max_err: float) -> tuple[np.ndarray, np.ndarray]:
    """Cheirality + reprojection check of normalised correspondences under x_j = R x_i + t.

    Returns (good mask, parallax angle in degrees per point)."""
    # Triangulation in closed form (elementwise, no per-point SVD): in camera j the ray of i
    # is t + l1 a (a = R x_i), the ray of j is l2 b; (l1, l2) minimise |t + l1 a - l2 b|, and
    # the point sits on the gap between the two closest points where the two angular
    # (image) errors have the least sum of squares: a fraction r_i^2 / (r_i^2 + r_j^2) of
    # the gap away from ray i, r = range along each ray.
    t = np.asarray(t, float).reshape(3)
    hi = _homog(x_i)
    b = _homog(x_j)
    a = hi @ R.T
    aa, bb, ab = np.sum(a * a, axis=1), np.sum(b * b, axis=1), np.sum(a * b, axis=1)
    at, bt = a @ t, b @ t
    det = aa * bb - ab * ab
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (ab * bt - bb * at) / det
        l2 = (aa * bt - ab * at) / det
    P1, P2 = t + l1[:, None] * a, l2[:, None] * b
    ri2, rj2 = l1**2 * aa, l2**2 * bb
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = ri2 / (ri2 + rj2)
    Xj = P1 + alpha[:, None] * (P2 - P1)
    X = (Xj - t) @ R  # in camera i
    z1, z2 = X[:, 2], Xj[:, 2]
    finite = np.isfinite(z1) & np.isfinite(z2) & (np.abs(det) > 1e-18)
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = np.sum((X[:, :2] / z1[:, None] - x_i) ** 2, axis=1)
        r2 = np.sum((Xj[:, :2] / z2[:, None] - x_j) ** 2, axis=1)
    # Parallax: the angle between the two viewing rays (independent of the triangulated depth).
    with np.errstate(divide="ignore", invalid="ignore"):
        par = np.degrees(np.arccos(np.clip(ab / np.sqrt(aa * bb), -1.0, 1.0)))
    good = finite & (z1 > 0) & (z2 > 0) & (r1 < max_err**2) & (r2 < max_err**2)
    # Rays parallel within the noise: the point is (near) infinity, where the closest-point
    # solution may flip behind a camera; it passes if the point at infinity along ray i lies
    # in front of both cameras and reprojects into j within the threshold.
    with np.errstate(divide="ignore", invalid="ignore"):
        r_inf = np.sum((a[:, :2] / a[:, 2:3] - x_j) ** 2, axis=1)
    good |= ~good & (a[:, 2] > 0) & (r_inf < max_err**2)
    return np.nan_to_num(good, nan=False).astype(bool), np.nan_to_num(par)


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(so3_log(Ra.T @ Rb))))


def _sampson(params: np.ndarray, R0: np.ndarray, x_i: np.ndarray, x_j: np.ndarray) -> np.ndarray:
    """Sampson residuals of x_j^T [t]x R x_i = 0 with R = R0 Exp(w), t = unit vector from spherical angles."""
    R = R0 @ so3_exp(params[:3])
    th, ph = params[3], params[4]
    t = np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
    E = hat(t) @ R
    hi = _homog(x_i)
    hj = _homog(x_j)
    Ex = hi @ E.T
    Etx = hj @ E
    num = np.sum(hj * Ex, axis=1)
    den = np.sqrt(Ex[:, 0] ** 2 + Ex[:, 1] ** 2 + Etx[:, 0] ** 2 + Etx[:, 1] ** 2) + 1e-15
    return num / den


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """Exp of one so(3) vector (the unbatched fast path of :func:`uavrel.lie.so3_exp`)."""
    th = float(np.sqrt(w @ w))
    K = _skew(w)
    if th < 1e-8:
        return np.eye(3) + K
    return np.eye(3) + (np.sin(th) / th) * K + ((1.0 - np.cos(th)) / th**2) * (K @ K)


def _t_from_angles(th: float, ph: float) -> np.ndarray:
    return np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])


_GENS = [np.array([[0.0, 0, 0], [0, 0, -1], [0, 1, 0]]), np.array([[0.0, 0, 1], [0, 0, 0], [-1, 0, 0]]),
         np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 0]])]


def _tangent(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis (b1, b2) of the tangent plane of the unit vector t."""
    tx = _skew(t)
    b1 = tx @ (np.array([1.0, 0, 0]) if abs(t[0]) < 0.9 else np.array([0, 1.0, 0]))
    b1 /= np.sqrt(b1 @ b1)
    return b1, tx @ b1


def _sampson_jacobian(R: np.ndarray, t: np.ndarray, hi: np.ndarray, hj: np.ndarray,
                      f_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sampson residuals (px) and their analytic Jacobian (n, 5) w.r.t. (w, a, b) at (R, t̂):
    R Exp(w) (right perturbation), t̂ + a b1 + b b2; also returns (b1, b2)."""
    b1, b2 = _tangent(t)
    E = _skew(t) @ R
    dE = np.stack([E @ g for g in _GENS] + [_skew(b1) @ R, _skew(b2) @ R])  # (5, 3, 3)
    Ex, Etx = hi @ E.T, hj @ E  # (n, 3)
    e = np.einsum("ij,ij->i", hj, Ex)
    g = Ex[:, 0] ** 2 + Ex[:, 1] ** 2 + Etx[:, 0] ** 2 + Etx[:, 1] ** 2 + 1e-30
    sg = np.sqrt(g)
    r = f_px * e / sg
    # One (n, 3) x (3, 15) product each: dEx[n, k, a] = (dE_k hi_n)_a, dEtx[n, k, a] = (dE_k^T hj_n)_a.
    dEx = (hi @ dE.transpose(2, 0, 1).reshape(3, 15)).reshape(-1, 5, 3)
    dEtx = (hj @ dE.transpose(1, 0, 2).reshape(3, 15)).reshape(-1, 5, 3)
    de = np.einsum("na,nka->nk", hj, dEx)
    dg = 2.0 * (Ex[:, None, 0] * dEx[..., 0] + Ex[:, None, 1] * dEx[..., 1]
                + Etx[:, None, 0] * dEtx[..., 0] + Etx[:, None, 1] * dEtx[..., 1])
    J = f_px * (de / sg[:, None] - 0.5 * (e / (g * sg))[:, None] * dg)  # (n, 5)
    return r, J, b1, b2


def _refine(R: np.ndarray, t: np.ndarray, x_i: np.ndarray, x_j: np.ndarray, f_px: float,
            iterations: int = 6, tol: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Newton (IRLS, Huber 1 px) refinement of (R, t̂) on the Sampson error of the inliers.

    Sampson distance is the first-order approximation of the reprojection error of
    eq. 3 with the 3-D points eliminated, so this is eq. 3's least-squares problem
    solved without carrying the points. Each step re-linearises on the manifold:
    R <- R Exp(w) (right perturbation), t̂ <- normalise(t̂ + a b1 + b b2) with (b1, b2)
    spanning the tangent plane of t̂; the Jacobian is analytic (dE/dθ for the five θ)."""
    t = t / np.linalg.norm(t)
    hi = _homog(x_i)
    hj = _homog(x_j)
    for _ in range(iterations):
        charge("refine_step")
        charge("refine_point", len(hi))
        r, J, b1, b2 = _sampson_jacobian(R, t, hi, hj, f_px)
        w = np.where(np.abs(r) <= 1.0, 1.0, 1.0 / np.maximum(np.abs(r), 1e-12))
        A = J.T @ (J * w[:, None]) + 1e-9 * np.eye(5)
        step = -np.linalg.solve(A, J.T @ (w * r))
        R = R @ _rodrigues(step[:3])
        t = t + step[3] * b1 + step[4] * b2
        t = t / np.sqrt(t @ t)
        if step @ step < tol * tol:  # 1e-5 rad = 0.0006 deg, far below the edge accuracy
            break
    return R, t


def edge_sigmas(rel: RelPoseCam, scale: float, floor_rad: float) -> tuple[float, float] | None:
    """(rotation, direction) sigmas (rad per axis) an edge hands to the factors: the fit's
    first-order sigmas x ``scale``, at least ``floor_rad``; None when the fit gave none."""
    if rel.sigma_rot_rad is None or rel.sigma_dir_rad is None:
        return None
    if not (np.isfinite(rel.sigma_rot_rad) and np.isfinite(rel.sigma_dir_rad)):
        return None
    return max(scale * rel.sigma_rot_rad, floor_rad), max(scale * rel.sigma_dir_rad, floor_rad)


def pose_sigmas(R: np.ndarray, t: np.ndarray, x_i: np.ndarray, x_j: np.ndarray, f_px: float) -> tuple[float, float]:
    """First-order standard deviations (rad) of the rotation (per axis) and of the direction
    (per tangent axis) of a pose fitted to these inlier correspondences.

    Covariance s² (JᵀJ)⁻¹ of the Sampson fit, s² the residual variance (px², n - 5 dof, from
    the median absolute residual so a few marginal inliers do not inflate it); the scalar
    sigmas are the RMS over the axes, sqrt(trace/3) and sqrt(trace/2). Few inliers, a short
    baseline (poorly conditioned direction) or a narrow spread of points all show here."""
    hi = _homog(x_i)
    hj = _homog(x_j)
    r, J, _, _ = _sampson_jacobian(R, t / np.linalg.norm(t), hi, hj, f_px)
    n = len(r)
    s2 = max((1.4826 * float(np.median(np.abs(r)))) ** 2, float(np.mean(r**2))) * n / max(n - 5, 1)
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return float("inf"), float("inf")
    return float(np.sqrt(max(np.trace(cov[:3, :3]), 0.0) / 3.0)), float(np.sqrt(max(np.trace(cov[3:, 3:]), 0.0) / 2.0))


def _residuals_px(R: np.ndarray, t: np.ndarray, x_i: np.ndarray, x_j: np.ndarray, f_px: float) -> np.ndarray:
    """Sampson errors (px) of all correspondences under x_j = R x_i + t."""
    E = _skew(t / np.linalg.norm(t)) @ R
    hi = _homog(x_i)
    hj = _homog(x_j)
    Ex, Etx = hi @ E.T, hj @ E
    num = np.einsum("ij,ij->i", hj, Ex)
    return f_px * num / (np.sqrt(Ex[:, 0] ** 2 + Ex[:, 1] ** 2 + Etx[:, 0] ** 2 + Etx[:, 1] ** 2) + 1e-15)


def _robust_cost(R: np.ndarray, t: np.ndarray, x_i: np.ndarray, x_j: np.ndarray, f_px: float, cap_px: float) -> float:
    """Sum of truncated squared Sampson errors (px²) — the model-competition score (lower is better)."""
    th = np.arccos(np.clip(t[2] / np.linalg.norm(t), -1, 1))
    ph = np.arctan2(t[1], t[0])
    r = f_px * _sampson(np.array([0.0, 0.0, 0.0, th, ph]), R, x_i, x_j)
    return float(np.sum(np.minimum(r**2, cap_px**2)))


# ----------------------------------------------------------------------------- estimate


def _fingerprint(f: Features) -> int:
    return zlib.crc32(f.descriptors.tobytes(), zlib.crc32(f.keypoints_px.tobytes()))


def estimate_relative_pose(feat_i: Features, feat_j: Features, K: np.ndarray, min_inliers: int = 15, *,
                           params: VerifyParams | None = None, debug: VerifyDebug | None = None,
                           up_ci: np.ndarray | None = None, up_cj: np.ndarray | None = None) -> RelPoseCam | None:
    """Pose of camera j in camera i from matched features, or None when it cannot be trusted.

    ``params`` overrides the verification settings; ``debug`` (if given) is filled with
    the matches, the inlier mask and the reason for a rejection. ``up_ci`` / ``up_cj``
    (optional, both or neither): the world "up" direction in each camera's frame, e.g.
    from the IMU's roll/pitch and T_bc; candidate poses that do not map up_cj onto up_ci
    within ``max_gravity_error_deg`` are discarded, which resolves the planar two-fold
    ambiguity of near-flat ground seen from high altitude.
    """
    p = params or VerifyParams()
    ups = None
    if up_ci is not None and up_cj is not None:
        ups = (np.asarray(up_ci, float) / np.linalg.norm(up_ci), np.asarray(up_cj, float) / np.linalg.norm(up_cj))
    if _fingerprint(feat_j) < _fingerprint(feat_i):
        sub = VerifyDebug() if debug is not None else None
        res = _estimate(feat_j, feat_i, K, min_inliers, p, sub, ups[::-1] if ups else None)
        if debug is not None and sub is not None:
            debug.pairs, debug.inlier_mask = sub.pairs[:, ::-1].copy(), sub.inlier_mask
            debug.score_ratio_h, debug.parallax_deg, debug.reason = sub.score_ratio_h, sub.parallax_deg, sub.reason
            debug.candidates, debug.n_support, debug.ambiguity_z = sub.candidates, sub.n_support, sub.ambiguity_z
        if res is None:
            return None
        R_ji = res.R_ci_cj  # camera i in camera j
        t_ji = res.t_dir_ci  # direction j -> i in camera j
        t_ij = -(R_ji.T @ t_ji)
        return RelPoseCam(R_ji.T, t_ij / np.linalg.norm(t_ij), res.inliers, res.matches, res.model,
                          res.sigma_rot_rad, res.sigma_dir_rad)
    return _estimate(feat_i, feat_j, K, min_inliers, p, debug, ups)


def _reject(debug: VerifyDebug | None, reason: str) -> None:
    if debug is not None:
        debug.reason = reason
    log.debug("pair rejected: %s", reason)
    return None


def _estimate(feat_i: Features, feat_j: Features, K: np.ndarray, min_inliers: int, p: VerifyParams,
              debug: VerifyDebug | None, ups: tuple[np.ndarray, np.ndarray] | None = None) -> RelPoseCam | None:
    K = np.asarray(K, dtype=np.float64)
    # max_hamming is per 256 bits; descriptors of fewer tests (a sending policy's subset) scale it
    width = 8 * feat_i.descriptors.shape[1]
    max_h = p.max_hamming if width == 256 else p.max_hamming * width / 256
    pairs, ratios = match_ratios(feat_i, feat_j, p.ratio, p.cross_check, max_h)
    if debug is not None:
        debug.pairs = pairs
        debug.inlier_mask = np.zeros(len(pairs), bool)
    n = len(pairs)
    if n < max(min_inliers, 8):
        return _reject(debug, f"{n} matches < {max(min_inliers, 8)}")
    p_i = feat_i.keypoints_px[pairs[:, 0]].astype(np.float64)
    p_j = feat_j.keypoints_px[pairs[:, 1]].astype(np.float64)
    Kinv = np.linalg.inv(K)
    x_i = (_homog(p_i) @ Kinv.T)[:, :2]
    x_j = (_homog(p_j) @ Kinv.T)[:, :2]
    f_px = float(np.sqrt(K[0, 0] * K[1, 1]))
    # Hypotheses first from the distinctive matches only (the RANSAC pool): their inlier
    # fraction is far higher, so RANSAC needs a fraction of the iterations; every model is
    # then scored, refined and checked on all matches. A pair the pool's models cannot verify
    # is tried once more with hypotheses from all matches (hard pairs: few distinctive inliers).
    pool = ratios < p.ransac_pool_ratio
    if pool.sum() >= max(min_inliers, 8) and not pool.all():
        res = _verify(p_i, p_j, x_i, x_j, pool, K, Kinv, f_px, min_inliers, p, debug, ups)
        if res is not None:
            return res
    return _verify(p_i, p_j, x_i, x_j, np.ones(n, bool), K, Kinv, f_px, min_inliers, p, debug, ups)


def _verify(p_i: np.ndarray, p_j: np.ndarray, x_i: np.ndarray, x_j: np.ndarray, pool: np.ndarray, K: np.ndarray,
            Kinv: np.ndarray, f_px: float, min_inliers: int, p: VerifyParams, debug: VerifyDebug | None,
            ups: tuple[np.ndarray, np.ndarray] | None) -> RelPoseCam | None:
    """E and H hypotheses from the ``pool`` matches, then model choice, refinement and checks on all matches."""
    n = len(p_i)
    charge("verify")
    charge("verify_match", n)
    charge("ransac_point", int(pool.sum()))
    if debug is not None:
        debug.ambiguity_z = float("nan")
    thr = p.ransac_threshold_px
    method = _METHODS[p.ransac_method]
    try:
        cv2.setRNGSeed(RANSAC_SEED)
        # The pool pass is capped (its inlier fraction is high; a pair it cannot verify is retried
        # on all matches with OpenCV's default cap), so a hard pair costs two bounded passes, not one long one.
        iters = p.ransac_pool_max_iters if not pool.all() else 1000  # 1000: OpenCV default
        E, _ = cv2.findEssentialMat(p_i[pool], p_j[pool], K, method=method, prob=p.ransac_prob, threshold=thr,
                                    maxIters=iters)
        cv2.setRNGSeed(RANSAC_SEED)
        H, _ = cv2.findHomography(p_i[pool], p_j[pool], method if method != cv2.LMEDS else cv2.RANSAC, 2.0 * thr,
                                  maxIters=2000, confidence=p.ransac_prob)
    except cv2.error as exc:
        return _reject(debug, f"estimator failed: {exc}")
    if E is None or E.shape[0] < 3:
        return _reject(debug, "no essential matrix")
    # findEssentialMat may return several stacked solutions; score each, keep the best.
    sigma = 1.0
    best_e = None
    for k in range(E.shape[0] // 3):
        Ek = E[3 * k : 3 * k + 3]
        F = Kinv.T @ Ek @ Kinv
        s_f, ok_f = _score_f(F, p_i, p_j, sigma)
        if best_e is None or s_f > best_e[1]:
            best_e = (Ek, s_f, ok_f)
    Ek, s_e, ok_e = best_e
    s_h, ok_h = _score_h(H, p_i, p_j, sigma) if H is not None else (0.0, np.zeros(n, bool))
    r_h = s_h / max(s_h + s_e, 1e-12)
    if debug is not None:
        debug.score_ratio_h = r_h
    max_err = 4.0 * thr / f_px
    # Candidates: the E decomposition passing cheirality, and every physically valid H decomposition.
    # With up-vector hints, decompositions whose rotation does not map up_ci onto up_cj are dropped
    # before their cheirality checks (x_j = R x_i + t, so up_cj = R up_ci for the true rotation): the
    # hint resolves E's twisted pair and H's planar two-fold ambiguity, so cheirality only picks the
    # sign of t among what remains.
    fits = None if ups is None else (lambda R: _gravity_ok(R, ups, p.max_gravity_error_deg))
    cands: list[tuple[np.ndarray, np.ndarray, str]] = []
    R_e, t_e, good_e, _ = _pose_from_e(Ek, x_i, x_j, ok_e, max_err, fits)
    if R_e is not None and good_e.sum() >= 5:
        cands.append((R_e, t_e, "E"))
    if H is not None:
        for R_h, t_h, _, _ in _pose_from_h(H, K, x_i, x_j, ok_h, max_err, fits) or []:
            cands.append((R_h, t_h, "H"))
    if not cands:
        return _reject(debug, "no decomposition with points in front of both cameras (and gravity-consistent)")
    # ORB-SLAM model selection: the chosen model's inliers carry the refinement and the scores.
    model = "H" if r_h > p.homography_ratio and H is not None else "E"
    # E and H often yield the same pose: refine one of each such pair (the chosen model's), since
    # refinement takes both to the same epipolar fit.
    cands.sort(key=lambda c: c[2] != model)
    uniq: list[tuple[np.ndarray, np.ndarray, str]] = []
    for c in cands:
        if not any(_angle_deg(c[0], u[0]) < _DUPLICATE_DEG and np.degrees(np.arccos(np.clip(c[1] @ u[1], -1, 1)))
                   < 4 * _DUPLICATE_DEG for u in uniq):
            uniq.append(c)
    cands = uniq
    support = ok_h if model == "H" else ok_e
    if support.sum() < min_inliers:
        return _reject(debug, f"{int(support.sum())} {model} inliers < {min_inliers}")
    scored = []
    cap = 2.0 * thr
    for R, t, label in cands:
        if p.refine:
            # Refine on the matches this candidate explains (its own inliers), seeded by the
            # chosen model's support, so no candidate is judged on another model's inlier set.
            own = support & (np.abs(_residuals_px(R, t, x_i, x_j, f_px)) < cap)
            if own.sum() >= 5:
                R, t = _refine(R, t, x_i[own], x_j[own], f_px)
            own = np.abs(_residuals_px(R, t, x_i, x_j, f_px)) < cap
            if own.sum() >= 5:
                R, t = _refine(R, t, x_i[own], x_j[own], f_px)
        if ups is not None and not _gravity_ok(R, ups, p.max_gravity_error_deg):
            continue
        good, par = _triangulate_check(R, t, x_i, x_j, max_err)
        # Competition score over *all* matches: truncated Sampson error, cheirality failures at the cap.
        r = _residuals_px(R, t, x_i, x_j, f_px)
        per = np.where(good, np.minimum(r**2, cap**2), cap**2)
        scored.append((float(np.sum(per)), R, t, label, good, par, per))
    if not scored:
        return _reject(debug, "no candidate consistent with gravity after refinement")
    scored.sort(key=lambda c: c[0])
    if debug is not None:
        debug.candidates = [(c[0], c[1].T, c[3], int(c[4].sum())) for c in scored]
        debug.n_support = int(support.sum())
    # After refinement every candidate is a general epipolar fit; the ORB-SLAM score ratio says
    # which model seeded the winner (the label), the refined robust cost picks the pose.
    cost, R, t, _, good, par, per = scored[0]
    # Reject when another pose, clearly different, explains the matches nearly as well (the
    # planar two-fold ambiguity, or E and H disagreeing): the cost gap must be significant
    # in units of the per-match residual variance of the best pose.
    n_good = max(int(good.sum()), 1)
    var = max((cost - cap**2 * (n - n_good)) / n_good, 0.05 * thr**2)
    for c2 in scored[1:]:
        if _angle_deg(c2[1], R) <= p.max_model_disagreement_deg:
            continue
        # Paired test of the gap: per-match cost differences, mean over its standard error.
        d = c2[6] - per
        z = float(d.sum() / max(np.sqrt(len(d)) * d.std(), 1e-12))
        if debug is not None and not np.isfinite(debug.ambiguity_z):
            debug.ambiguity_z = z
        if (c2[0] - cost) / var < p.ambiguity_margin:
            return _reject(debug, f"ambiguous: {c2[3]} pose {_angle_deg(c2[1], R):.1f} deg away costs "
                                  f"{c2[0]:.1f} vs {cost:.1f} (margin {(c2[0] - cost) / var:.1f})")
    n_in = int(good.sum())
    if n_in < min_inliers:
        return _reject(debug, f"{n_in} inliers < {min_inliers}")
    if n_in < p.min_inlier_ratio * n:
        return _reject(debug, f"inlier ratio {n_in / n:.2f} < {p.min_inlier_ratio}")
    med_par = float(np.median(par[good]))
    if debug is not None:
        debug.parallax_deg = med_par
    if med_par < p.min_parallax_deg:
        return _reject(debug, f"parallax {med_par:.2f} deg < {p.min_parallax_deg}")
    # x_j = R x_i + t  ->  camera j in camera i: R_ci_cj = R^T, centre direction -R^T t.
    R_ci_cj = R.T
    t_dir = -R.T @ t.reshape(3)
    s_rot, s_dir = pose_sigmas(R, t, x_i[good], x_j[good], f_px)
    if not s_rot <= np.radians(p.max_sigma_rot_deg):
        # A weakly constrained fit (few or clustered inliers, wide pixels): wrong poses hide here.
        return _reject(debug, f"rotation sigma {np.degrees(s_rot):.2f} deg > {p.max_sigma_rot_deg}")
    if debug is not None:
        debug.inlier_mask = good
        debug.reason = "accepted"
    return RelPoseCam(R_ci_cj, t_dir / np.linalg.norm(t_dir), n_in, n, model, s_rot, s_dir)


def _gravity_ok(R: np.ndarray, ups: tuple[np.ndarray, np.ndarray], max_deg: float) -> bool:
    """Whether x_j = R x_i maps up_ci onto up_cj within ``max_deg``."""
    return bool(np.degrees(np.arccos(np.clip((R @ ups[0]) @ ups[1], -1, 1))) <= max_deg)


def _pose_from_e(E: np.ndarray, x_i: np.ndarray, x_j: np.ndarray, ok: np.ndarray, max_err: float, fits=None):
    """The decomposition of E with most inliers in front of both cameras (among the rotations
    ``fits`` accepts, when given)."""
    if ok.sum() < 5:
        return None, None, np.zeros(len(x_i), bool), np.zeros(len(x_i))
    R1, R2, t = cv2.decomposeEssentialMat(E)
    best = None
    xi_s, xj_s = x_i[ok], x_j[ok]  # only the model's support can vote
    for R in (R1, R2):
        if fits is not None and not fits(R):
            continue
        for tt in (t.ravel(), -t.ravel()):
            g_s, par_s = _triangulate_check(R, tt, xi_s, xj_s, max_err)
            if best is None or g_s.sum() > best[2].sum():
                best = (R, tt, g_s, par_s)
    if best is None:
        return None, None, np.zeros(len(x_i), bool), np.zeros(len(x_i))
    R, tt, g_s, par_s = best
    good, par = np.zeros(len(x_i), bool), np.zeros(len(x_i))
    good[ok], par[ok] = g_s, par_s
    return R, tt, good, par


def _pose_from_h(H: np.ndarray, K: np.ndarray, x_i: np.ndarray, x_j: np.ndarray, ok: np.ndarray, max_err: float,
                 fits=None):
    """Physically valid decompositions of H (ORB-SLAM style): most good triangulations, ambiguity kept
    (among the rotations ``fits`` accepts, when given)."""
    try:
        n_sol, Rs, ts, _ = cv2.decomposeHomographyMat(H, K)
    except cv2.error:
        return None
    scored = []
    for R, t in zip(Rs, ts):
        if fits is not None and not fits(R):
            continue
        tt = t.ravel()
        if np.linalg.norm(tt) < 1e-9:
            continue
        tt = tt / np.linalg.norm(tt)
        g_s, par_s = _triangulate_check(R, tt, x_i[ok], x_j[ok], max_err)  # only the support votes
        good, par = np.zeros(len(x_i), bool), np.zeros(len(x_i))
        good[ok], par[ok] = g_s, par_s
        scored.append((R, tt, good, par))
    if not scored:
        return None
    scored.sort(key=lambda c: -int(c[2].sum()))
    best = int(scored[0][2].sum())
    if best < 5:
        return None
    # Keep every solution nearly as good as the best (the planar two-fold ambiguity).
    return [c for c in scored if c[2].sum() >= 0.75 * best]
