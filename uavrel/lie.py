"""SO(3)/SE(3) operations used everywhere in uavrel.

Rotations are 3x3 numpy matrices (body to world); poses are :class:`Pose`
(R, t) with t in metres. The solver perturbs rotations on the right,
``R <- R Exp(dtheta)``, and translations additively, ``t <- t + dt``.
All functions accept stacked inputs with a leading batch dimension where noted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_EPS = 1e-10


def hat(v: np.ndarray) -> np.ndarray:
    """Skew matrix [v]x of a 3-vector (or of a stack (..., 3))."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula; ``w`` has shape (3,) or (n, 3)."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = hat(w)
    small = theta < 1e-8
    th = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(th)) / th**2)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a * K + b * (K @ K)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`so3_exp`, angle in [0, pi]; ``R`` has shape (3,3) or (n,3,3)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R, axis1=-2, axis2=-1)
    cos = np.clip((tr - 1.0) / 2.0, -1.0, 1.0)
    vee = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1
    )
    # atan2(sin, cos) keeps full precision near 0 and pi, where arccos alone loses ~sqrt(eps).
    theta = np.arctan2(0.5 * np.linalg.norm(vee, axis=-1), cos)
    sin = np.sin(theta)
    small = theta < 1e-6
    scale = np.where(small, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(small, 1.0, sin)))
    w = scale[..., None] * vee
    # Near pi the antisymmetric part vanishes; recover the axis from the symmetric part.
    near_pi = theta > np.pi - 1e-4
    if np.any(near_pi):
        Rs = R[near_pi] if R.ndim == 3 else R[None]
        ths = theta[near_pi] if R.ndim == 3 else np.atleast_1d(theta)
        fixed = []
        for Rk, th in zip(Rs, ths):
            # Symmetric part only: (R + R^T)/2 = cos(th) I + (1 - cos(th)) a a^T exactly, whereas
            # (R + I)/2 keeps an antisymmetric sin(th)/2 term that biased the axis by ~(pi - th).
            c = np.cos(th)
            B = ((Rk + Rk.T) / 2.0 - c * np.eye(3)) / (1.0 - c)
            k = int(np.argmax(np.diag(B)))
            axis = B[:, k] / np.sqrt(max(B[k, k], _EPS))
            v = np.array([Rk[2, 1] - Rk[1, 2], Rk[0, 2] - Rk[2, 0], Rk[1, 0] - Rk[0, 1]])
            if axis @ v < 0:
                axis = -axis
            fixed.append(axis / np.linalg.norm(axis) * th)
        if R.ndim == 3:
            w[near_pi] = np.array(fixed)
        else:
            w = fixed[0]
    return w


def right_jacobian_inv(w: np.ndarray) -> np.ndarray:
    """J_r^{-1}(w) of SO(3): d Log(Exp(w) Exp(d)) / d d at d = 0. Shape (...,3) -> (...,3,3)."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = hat(w)
    small = theta < 1e-5
    th = np.where(small, 1.0, theta)
    c = np.where(small, 1.0 / 12.0, 1.0 / th**2 - (1.0 + np.cos(th)) / (2.0 * th * np.sin(th)))
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + 0.5 * K + c * (K @ K)


def project_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation to a 3x3 matrix (Frobenius norm)."""
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def quat_from_R(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] with w >= 0 from a rotation matrix."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2.0
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    else:
        k = int(np.argmax(np.diag(R)))
        if k == 0:
            s = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
            q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
        elif k == 1:
            s = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
            q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
        else:
            s = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
            q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q = q / np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def R_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix from a quaternion [w, x, y, z] (normalised here)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rot_z(yaw_rad: float) -> np.ndarray:
    """Rotation about the z (up) axis."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(pitch_rad: float) -> np.ndarray:
    """Rotation about the y axis."""
    c, s = np.cos(pitch_rad), np.sin(pitch_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_x(roll_rad: float) -> np.ndarray:
    """Rotation about the x axis."""
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def R_from_ypr(yaw_rad: float, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (aerospace ZYX convention)."""
    return rot_z(yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad)


def ypr_from_R(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles [yaw, pitch, roll] in radians (inverse of :func:`R_from_ypr`)."""
    R = np.asarray(R, dtype=float)
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([yaw, pitch, roll], axis=-1)


def wrap_angle_deg(a: np.ndarray) -> np.ndarray:
    """Wrap angles in degrees into (-180, 180]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + 180.0, 360.0) - 180.0
    return np.where(w == -180.0, 180.0, w)


def geodesic_deg(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle of R_a^T R_b in degrees (stacked inputs allowed)."""
    M = np.swapaxes(R_a, -1, -2) @ R_b
    c = np.clip((np.trace(M, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return np.degrees(np.arccos(c))


@dataclass(frozen=True)
class Pose:
    """A rigid transform (body to parent frame): x_parent = R x_body + t."""

    R: np.ndarray
    t: np.ndarray

    @staticmethod
    def identity() -> "Pose":
        return Pose(np.eye(3), np.zeros(3))

    def compose(self, other: "Pose") -> "Pose":
        """self * other."""
        return Pose(self.R @ other.R, self.R @ other.t + self.t)

    def inverse(self) -> "Pose":
        return Pose(self.R.T, -self.R.T @ self.t)

    def apply(self, p: np.ndarray) -> np.ndarray:
        """Transform points (3,) or (n, 3)."""
        return np.asarray(p) @ self.R.T + self.t

    def retract(self, delta: np.ndarray) -> "Pose":
        """Right perturbation: delta = [dtheta(3), dt(3)]."""
        return Pose(self.R @ so3_exp(delta[:3]), self.t + delta[3:])

    def to_dict(self) -> dict:
        """JSON form used in run directories: {"t": [x,y,z], "q": [w,x,y,z]}."""
        return {"t": [float(x) for x in self.t], "q": [float(x) for x in quat_from_R(self.R)]}

    @staticmethod
    def from_dict(d: dict) -> "Pose":
        return Pose(R_from_quat(np.asarray(d["q"], dtype=float)), np.asarray(d["t"], dtype=float))
