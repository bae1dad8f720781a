"""Whitened residuals and analytic Jacobians of every factor type, vectorised over factors.

Each residual function takes stacked states of the factor ends (rotations ``(m,3,3)``,
translations ``(m,3)``, metres) plus the stacked measurement data, and returns the whitened
residuals ``r`` of shape ``(m, k)`` and, if asked, the Jacobians with respect to the right
perturbation of each end, ``(m, k, 6)`` with tangent order ``[dtheta(3), dt(3)]``
(``R <- R Exp(dtheta)``, ``t <- t + dt``, see :mod:`uavrel.lie`). No Python loop runs over
factors; :mod:`uavrel.graph.problem` gathers the arrays once per problem.

Factor types (wang2023 eqs. 4-7, with the corrections of DESIGN.md):

- range (eq. 4): ``(||t_i - t_j|| - d) / sigma``;
- detection (eqs. 2 and 5, corrected): pixel reprojection of UAV j's centre into UAV i's
  camera, the world-to-camera transform being the inverse of ``T_wb^i T_bc``;
- common-view rotation (eq. 6): the *geodesic* ``Log(R_ij^T R_i^T R_j) / sigma`` instead of
  the paper's chordal ``||R_ij^-1 R_i^-1 R_j - I||_F`` (same minimiser for small noise, and a
  residual whose whitening by a 1-sigma angle is meaningful);
- common-view translation (eq. 7, corrected): ``(t_j - t_i - d R_i t_dir) / sigma_tr`` with the
  measured direction in UAV i's body frame, ``sigma_tr = sqrt(sigma_d^2 + (d sigma_dir)^2)``;
- pose prior: ``[Log(R0^T R) / sigma_rot, (t - t0) / sigma_t]``;
- relative pose (g2o ``EDGE_SE3:QUAT``), in two costs: ``geodesic`` (error
  ``[Z_R^T (R_i^T (t_j - t_i) - Z_t), Log(Z_R^T R_i^T R_j)]`` whitened by the edge's 6x6
  information, translation first as in g2o; the information of the rotation block is used
  as given, as GTSAM's g2o reader does, though g2o's own error is the quaternion vector part)
  and ``chordal`` (the SE-Sync objective ``kappa ||R_j - R_i Z_R||_F^2 + tau ||t_j - t_i -
  R_i Z_t||^2`` with kappa, tau from the information as in BASELINES.md section 0), which is
  what the published optima of /work/shared/data/g2o refer to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavrel.camera import Camera
from uavrel.graph.measurements import CommonView, Detection, PosePrior, Range
from uavrel.lie import Pose, hat, so3_log

#: Depth (m) below which the detection factor clamps the camera-frame z (see detection_residual).
Z_MIN_M = 0.5
#: Distance (m) below which the range factor's direction is undefined; used as a floor.
_RANGE_EPS_M = 1e-9

_GENERATORS = hat(np.eye(3))  # (3,3,3): G_k = [e_k]x


_HAT_MAP = _GENERATORS.reshape(3, 9)  # v @ _HAT_MAP = vec([v]x), row-major
_NEAR_PI = np.pi - 1e-4


def _hat(v: np.ndarray) -> np.ndarray:
    """[v]x of stacked (m,3) vectors with one matmul (hot path; same as lie.hat)."""
    return (v @ _HAT_MAP).reshape(-1, 3, 3)


def log_jrinv(M: np.ndarray, jac: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Log of stacked rotations (m,3,3) and, if ``jac``, J_r^{-1} of the result (m,3,3).

    Same values as lie.so3_log / lie.right_jacobian_inv with fewer numpy calls (the local
    solves are dominated by call overhead); rows within 1e-4 rad of pi use lie.so3_log.
    J_r^{-1} = I + K/2 + c K^2 with c = 1/th^2 - sin(th) / (2 th (1 - cos(th))), the form that
    stays finite at th = pi (c -> 1/pi^2), and c = 1/12 + th^2/720 for small th.
    """
    vee = np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], axis=1)
    s2 = 0.5 * np.sqrt(np.einsum("mk,mk->m", vee, vee))
    c = 0.5 * (M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2] - 1.0)
    th = np.arctan2(s2, c)
    small = th < 1e-6
    scale = np.where(small, 0.5 + th * th / 12.0, th / (2.0 * np.where(small, 1.0, s2)))
    phi = scale[:, None] * vee
    far = th > _NEAR_PI
    if far.any():
        phi[far] = so3_log(M[far])
        th = np.where(far, np.linalg.norm(phi, axis=1), th)
    if not jac:
        return phi, None
    tiny = th < 1e-4
    tt = np.where(tiny, 1.0, th)
    coef = np.where(tiny, 1.0 / 12.0 + th * th / 720.0,
                    1.0 / tt**2 - np.sin(tt) / (2.0 * tt * np.where(tiny, 1.0, 1.0 - np.cos(tt))))
    J = (phi[:, :, None] * phi[:, None, :]) * coef[:, None, None]
    d = 1.0 - coef * th * th
    J[:, 0, 0] += d
    J[:, 1, 1] += d
    J[:, 2, 2] += d
    J += 0.5 * _hat(phi)
    return phi, J


def _T(a: np.ndarray) -> np.ndarray:
    return np.swapaxes(a, -1, -2)


def _mv(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Stacked matrix-vector product (m,a,b) x (m,b) -> (m,a)."""
    return np.matmul(A, v[..., None])[..., 0]


@dataclass(frozen=True)
class RelativePose:
    """A relative-pose edge as in g2o ``EDGE_SE3:QUAT``: pose of j in i's frame, ``Z = X_i^-1 X_j``.

    ``information`` is the 6x6 information matrix in g2o order (translation rows first,
    then rotation).
    """

    i: int
    j: int
    pose: Pose
    information: np.ndarray


# ----------------------------------------------------------------------------- data arrays


@dataclass(frozen=True)
class RangeData:
    d_m: np.ndarray      # (m,)
    sigma_m: np.ndarray  # (m,)

    @staticmethod
    def from_records(ms: list[Range]) -> "RangeData":
        return RangeData(np.array([m.d_m for m in ms], float), np.array([m.sigma_m for m in ms], float))


@dataclass(frozen=True)
class DetectionData:
    u_px: np.ndarray      # (m,2)
    sigma_px: np.ndarray  # (m,)
    fx: float
    fy: float
    cx: float
    cy: float
    R_bc: np.ndarray      # (3,3) camera -> body
    t_bc: np.ndarray      # (3,) camera centre in the body frame (m)
    z_min_m: float = Z_MIN_M

    @staticmethod
    def from_records(ms: list[Detection], camera: Camera, z_min_m: float = Z_MIN_M) -> "DetectionData":
        u = np.array([m.u_px for m in ms], float).reshape(-1, 2)
        return DetectionData(
            u, np.array([m.sigma_px for m in ms], float), camera.fx, camera.fy, camera.cx, camera.cy,
            np.asarray(camera.T_bc.R, float), np.asarray(camera.T_bc.t, float), z_min_m,
        )


@dataclass(frozen=True)
class RotationData:
    R_ij: np.ndarray       # (m,3,3) measured R_i^T R_j
    sigma_rad: np.ndarray  # (m,)

    @staticmethod
    def from_records(ms: list[CommonView]) -> "RotationData":
        return RotationData(
            np.array([m.R_ij for m in ms], float).reshape(-1, 3, 3), np.array([m.sigma_rot_rad for m in ms], float)
        )


@dataclass(frozen=True)
class TranslationData:
    t_dir: np.ndarray    # (m,3) unit direction i -> j in i's body frame
    d_m: np.ndarray      # (m,)
    sigma_m: np.ndarray  # (m,) sqrt(sigma_d^2 + (d sigma_dir)^2)

    @staticmethod
    def from_records(ms: list[CommonView]) -> "TranslationData":
        d = np.array([m.d_m for m in ms], float)
        s_d = np.array([m.sigma_d_m for m in ms], float)
        s_dir = np.array([m.sigma_dir_rad for m in ms], float)
        t_dir = np.array([m.t_dir_ij for m in ms], float).reshape(-1, 3)
        t_dir = t_dir / np.linalg.norm(t_dir, axis=1, keepdims=True).clip(1e-12)
        return TranslationData(t_dir, d, np.sqrt(s_d**2 + (d * s_dir) ** 2))


@dataclass(frozen=True)
class PriorData:
    R0: np.ndarray             # (m,3,3)
    t0: np.ndarray             # (m,3)
    sigma_rot_rad: np.ndarray  # (m,)
    sigma_t_m: np.ndarray      # (m,)

    @staticmethod
    def from_records(ps: list[PosePrior]) -> "PriorData":
        return PriorData(
            np.array([p.pose.R for p in ps], float).reshape(-1, 3, 3),
            np.array([p.pose.t for p in ps], float).reshape(-1, 3),
            np.array([p.sigma_rot_rad for p in ps], float), np.array([p.sigma_t_m for p in ps], float),
        )


@dataclass(frozen=True)
class PositionData:
    t0: np.ndarray             # (m,3)
    sigma_m: np.ndarray        # (m,)

    @staticmethod
    def from_records(ps) -> "PositionData":
        return PositionData(np.array([p.t_m for p in ps], float).reshape(-1, 3),
                            np.array([p.sigma_m for p in ps], float))


@dataclass(frozen=True)
class RelPoseData:
    Z_R: np.ndarray       # (m,3,3)
    Z_t: np.ndarray       # (m,3)
    sqrt_info: np.ndarray  # (m,6,6) S with S^T S = information (g2o order: t, rot)

    @staticmethod
    def from_records(es: list[RelativePose]) -> "RelPoseData":
        info = np.array([e.information for e in es], float).reshape(-1, 6, 6)
        info = 0.5 * (info + _T(info))
        L = np.linalg.cholesky(info)  # info = L L^T -> S = L^T
        return RelPoseData(
            np.array([e.pose.R for e in es], float).reshape(-1, 3, 3),
            np.array([e.pose.t for e in es], float).reshape(-1, 3), _T(L).copy(),
        )


@dataclass(frozen=True)
class ChordalData:
    Z_R: np.ndarray        # (m,3,3)
    Z_t: np.ndarray        # (m,3)
    sqrt_kappa: np.ndarray  # (m,)
    sqrt_tau: np.ndarray    # (m,)

    @staticmethod
    def from_records(es: list[RelativePose]) -> "ChordalData":
        info = np.array([e.information for e in es], float).reshape(-1, 6, 6)
        kappa, tau = kappa_tau(info)
        return ChordalData(
            np.array([e.pose.R for e in es], float).reshape(-1, 3, 3),
            np.array([e.pose.t for e in es], float).reshape(-1, 3), np.sqrt(kappa), np.sqrt(tau),
        )


def kappa_tau(info: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SE-Sync weights from g2o information (m,6,6): tau = 3/tr(Lam_tt^-1), kappa = 3/(2 tr(Lam_RR^-1))."""
    S_t = np.linalg.inv(info[:, :3, :3])
    S_R = np.linalg.inv(info[:, 3:, 3:])
    return 3.0 / (2.0 * np.trace(S_R, axis1=1, axis2=2)), 3.0 / np.trace(S_t, axis1=1, axis2=2)


# ----------------------------------------------------------------------------- residuals

def range_residual(R_i, t_i, R_j, t_j, data: RangeData, jac: bool = True):
    """Eq. 4: r = (||t_i - t_j|| - d) / sigma, shape (m,1). Rotations do not enter."""
    diff = t_i - t_j
    n = np.sqrt(np.einsum("mk,mk->m", diff, diff))
    r = ((n - data.d_m) / data.sigma_m)[:, None]
    if not jac:
        return r, None, None
    m = len(n)
    u = diff / (np.maximum(n, _RANGE_EPS_M) * data.sigma_m)[:, None]
    J_i = np.zeros((m, 1, 6))
    J_i[:, 0, 3:] = u
    J_j = -J_i
    return r, J_i, J_j


def detection_residual(R_i, t_i, R_j, t_j, data: DetectionData, jac: bool = True):
    """Eqs. 2/5 corrected: pixel of UAV j's centre in UAV i's camera minus the measurement, / sigma_px.

    ``p_c = R_bc^T (R_i^T (t_j - t_i) - t_bc)``; ``u = [fx x/z + cx, fy y/z + cy]``.
    Guard: the depth is clamped, ``z <- max(z, z_min_m)``. The residual stays finite for a
    target at or behind the camera (it is then large unless x, y are small) and the Jacobian
    is the exact derivative of the clamped function (no depth term while clamped), so the
    solver sees a consistent, bounded linearisation. A target estimated behind the camera
    can still mimic a centred detection (x, y ~ 0); LTI's start keeps targets in front.
    """
    d = t_j - t_i
    p_b = np.einsum("mji,mj->mi", R_i, d)           # R_i^T (t_j - t_i)
    p_c = (p_b - data.t_bc) @ data.R_bc              # R_bc^T (p_b - t_bc)
    z = p_c[:, 2]
    clamped = z < data.z_min_m
    zc = np.where(clamped, data.z_min_m, z)
    inv_z = 1.0 / zc
    s = data.sigma_px
    ux = data.fx * p_c[:, 0] * inv_z + data.cx
    uy = data.fy * p_c[:, 1] * inv_z + data.cy
    r = np.stack([(ux - data.u_px[:, 0]) / s, (uy - data.u_px[:, 1]) / s], axis=1)
    if not jac:
        return r, None, None
    m = len(z)
    dz = np.where(clamped, 0.0, 1.0)
    P = np.zeros((m, 2, 3))                           # d u / d p_c, whitened
    P[:, 0, 0] = data.fx * inv_z / s
    P[:, 0, 2] = -data.fx * p_c[:, 0] * inv_z**2 * dz / s
    P[:, 1, 1] = data.fy * inv_z / s
    P[:, 1, 2] = -data.fy * p_c[:, 1] * inv_z**2 * dz / s
    PR = P @ data.R_bc.T                              # d r / d p_b
    B = PR @ _T(R_i)                                  # d r / d t_j  (p_b = R_i^T d)
    J_i = np.empty((m, 2, 6))
    J_i[:, :, :3] = PR @ _hat(p_b)                     # d p_b / d theta_i = [p_b]x
    J_i[:, :, 3:] = -B
    J_j = np.zeros((m, 2, 6))
    J_j[:, :, 3:] = B
    return r, J_i, J_j


def rotation_residual(R_i, t_i, R_j, t_j, data: RotationData, jac: bool = True):
    """Eq. 6, geodesic form: r = Log(R_ij^T R_i^T R_j) / sigma, shape (m,3)."""
    RiRj = _T(R_i) @ R_j
    phi, Jr = log_jrinv(_T(data.R_ij) @ RiRj, jac)
    inv_s = (1.0 / data.sigma_rad)[:, None]
    r = phi * inv_s
    if not jac:
        return r, None, None
    m = len(phi)
    Jr = Jr * inv_s[:, :, None]
    J_i = np.zeros((m, 3, 6))
    J_i[:, :, :3] = -Jr @ _T(RiRj)                    # E Exp(-R_j^T R_i dtheta)
    J_j = np.zeros((m, 3, 6))
    J_j[:, :, :3] = Jr
    return r, J_i, J_j


def translation_residual(R_i, t_i, R_j, t_j, data: TranslationData, jac: bool = True):
    """Eq. 7 corrected: r = (t_j - t_i - d R_i t_dir) / sigma_tr, shape (m,3)."""
    Rt = _mv(R_i, data.t_dir)
    inv_s = 1.0 / data.sigma_m
    r = (t_j - t_i - data.d_m[:, None] * Rt) * inv_s[:, None]
    if not jac:
        return r, None, None
    m = len(inv_s)
    eye = np.eye(3) * inv_s[:, None, None]
    J_i = np.empty((m, 3, 6))
    J_i[:, :, :3] = R_i @ _hat(data.t_dir) * (data.d_m * inv_s)[:, None, None]   # -d R_i Exp(dth) t_dir
    J_i[:, :, 3:] = -eye
    J_j = np.zeros((m, 3, 6))
    J_j[:, :, 3:] = eye
    return r, J_i, J_j


def prior_residual(R, t, data: PriorData, jac: bool = True):
    """Pose prior: r = [Log(R0^T R) / sigma_rot, (t - t0) / sigma_t], shape (m,6)."""
    phi, Jr = log_jrinv(_T(data.R0) @ R, jac)
    inv_r = (1.0 / data.sigma_rot_rad)[:, None]
    inv_t = (1.0 / data.sigma_t_m)[:, None]
    r = np.concatenate([phi * inv_r, (t - data.t0) * inv_t], axis=1)
    if not jac:
        return r, None
    m = len(phi)
    J = np.zeros((m, 6, 6))
    J[:, :3, :3] = Jr * inv_r[:, :, None]
    J[:, 3:, 3:] = np.eye(3) * inv_t[:, :, None]
    return r, J


def position_residual(R, t, data: PositionData, jac: bool = True):
    """Position prior (a GNSS fix): r = (t - t0) / sigma, shape (m,3); translations are perturbed
    additively, so the Jacobian is I / sigma on the translation and zero on the rotation."""
    inv = (1.0 / data.sigma_m)[:, None]
    r = (t - data.t0) * inv
    if not jac:
        return r, None
    J = np.zeros((len(r), 3, 6))
    J[:, :, 3:] = np.eye(3) * inv[:, :, None]
    return r, J


def relpose_residual(R_i, t_i, R_j, t_j, data: RelPoseData, jac: bool = True):
    """Geodesic relative-pose error whitened by the 6x6 information, shape (m,6)."""
    p = np.einsum("mji,mj->mi", R_i, t_j - t_i)     # R_i^T (t_j - t_i)
    ZRt = _T(data.Z_R)
    e_t = _mv(ZRt, p - data.Z_t)
    RiRj = _T(R_i) @ R_j
    phi, Jr = log_jrinv(ZRt @ RiRj, jac)
    e = np.concatenate([e_t, phi], axis=1)
    r = _mv(data.sqrt_info, e)
    if not jac:
        return r, None, None
    m = len(phi)
    A = ZRt @ _T(R_i)
    Je_i = np.zeros((m, 6, 6))
    Je_i[:, :3, :3] = ZRt @ _hat(p)
    Je_i[:, :3, 3:] = -A
    Je_i[:, 3:, :3] = -Jr @ _T(RiRj)
    Je_j = np.zeros((m, 6, 6))
    Je_j[:, :3, 3:] = A
    Je_j[:, 3:, :3] = Jr
    return r, data.sqrt_info @ Je_i, data.sqrt_info @ Je_j


def chordal_residual(R_i, t_i, R_j, t_j, data: ChordalData, jac: bool = True):
    """SE-Sync chordal error: [sqrt(kappa) vec(R_j - R_i Z_R), sqrt(tau) (t_j - t_i - R_i Z_t)], (m,12).

    0.5 * sum ||r||^2 is half of the SE-Sync objective f (the dpgo convention).
    """
    m = len(data.sqrt_tau)
    sk = data.sqrt_kappa[:, None]
    st = data.sqrt_tau[:, None]
    RiZ = R_i @ data.Z_R
    rR = (R_j - RiZ).reshape(m, 9) * sk
    rt = (t_j - t_i - _mv(R_i, data.Z_t)) * st
    r = np.concatenate([rR, rt], axis=1)
    if not jac:
        return r, None, None
    # d vec(R Exp(d)) / d d_k = vec(R G_k); G_k Z for the R_i Z term.
    dRj = np.einsum("mab,kbc->mack", R_j, _GENERATORS).reshape(m, 9, 3)
    GZ = np.einsum("kab,mbc->mkac", _GENERATORS, data.Z_R)            # (m,3,3,3): G_k Z
    dRiZ = np.einsum("mab,mkbc->mack", R_i, GZ).reshape(m, 9, 3)
    J_i = np.zeros((m, 12, 6))
    J_i[:, :9, :3] = -dRiZ * sk[:, :, None]
    J_i[:, 9:, :3] = R_i @ _hat(data.Z_t) * st[:, :, None]
    J_i[:, 9:, 3:] = -np.eye(3) * st[:, :, None]
    J_j = np.zeros((m, 12, 6))
    J_j[:, :9, :3] = dRj * sk[:, :, None]
    J_j[:, 9:, 3:] = np.eye(3) * st[:, :, None]
    return r, J_i, J_j
