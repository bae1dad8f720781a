"""Pinhole camera model with its body mounting.

Frames: body FLU (x forward, y left, z up); camera x right, y down, z forward.
``T_bc`` maps camera coordinates into the body frame. The world-to-camera transform
of UAV i is the *inverse* of T_wb^i T_bc (DESIGN.md correction of the paper's eq. 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavrel.lie import Pose, rot_y, rot_z

#: Camera axes expressed in the body frame for a forward-looking camera.
R_BC_FORWARD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def mounting(pitch_down_deg: float = 0.0, yaw_deg: float = 0.0, t_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Pose:
    """T_bc of a forward camera tilted down by ``pitch_down_deg`` and turned by ``yaw_deg`` (left positive)."""
    R = rot_z(np.radians(yaw_deg)) @ rot_y(np.radians(pitch_down_deg)) @ R_BC_FORWARD
    return Pose(R, np.asarray(t_m, dtype=float))


@dataclass(frozen=True)
class Camera:
    """Intrinsics (pixels) and mounting of one camera."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    T_bc: Pose

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def world_to_camera(self, T_wb: Pose, p_w: np.ndarray) -> np.ndarray:
        """Points (n,3) or (3,) in the world -> camera frame of a UAV at pose T_wb."""
        T_wc = T_wb.compose(self.T_bc)
        return (np.asarray(p_w) - T_wc.t) @ T_wc.R

    def project(self, p_c: np.ndarray) -> np.ndarray:
        """Camera-frame points (n,3) -> pixels (n,2). No visibility test."""
        p_c = np.atleast_2d(p_c)
        z = p_c[:, 2]
        return np.stack([self.fx * p_c[:, 0] / z + self.cx, self.fy * p_c[:, 1] / z + self.cy], axis=1)

    def in_image(self, uv: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Boolean mask of pixels inside the image (with an optional margin)."""
        uv = np.atleast_2d(uv)
        return (
            (uv[:, 0] >= margin_px)
            & (uv[:, 0] < self.width - margin_px)
            & (uv[:, 1] >= margin_px)
            & (uv[:, 1] < self.height - margin_px)
        )

    def bearing_body(self, uv: np.ndarray) -> np.ndarray:
        """Unit bearing(s) in the body frame of pixel(s) (n,2) -> (n,3); ignores the camera offset."""
        uv = np.atleast_2d(uv)
        rays = np.stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy, np.ones(len(uv))], axis=1)
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        return rays @ self.T_bc.R.T

    def to_dict(self) -> dict:
        return {
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
            "width": self.width, "height": self.height, "T_bc": self.T_bc.to_dict(),
        }
