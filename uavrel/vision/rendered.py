"""The rendered-image front end: each UAV renders its own view and runs ORB on it.

:class:`RenderedFrontEnd` implements :class:`uavrel.sensors.frontend.FrontEnd`. The
scene is built once per process per (config, seed) and shared by every front end in
that process (the in-process executor holds all nodes in one process). Per-UAV
photometric variation — exposure gain and offset per UAV, pixel noise per (UAV,
period), optional blur — comes from RNGs keyed by (seed, purpose, ids), so the image
of a UAV at a pose is reproducible.
"""

from __future__ import annotations

import logging
from functools import lru_cache

import cv2
import numpy as np

from uavrel.camera import Camera
from uavrel.lie import Pose
from uavrel.rng import rng_for
from uavrel.sensors.frontend import Features
from uavrel.vision.config import RenderedConfig
from uavrel.vision.orb import OrbExtractor
from uavrel.vision.render import Renderer
from uavrel.vision.scene import Scene, build_scene

log = logging.getLogger(__name__)


def _normal_lut() -> np.ndarray:
    """Inverse normal CDF at the 256 byte levels, rescaled to unit variance."""
    from statistics import NormalDist
    q = np.array([NormalDist().inv_cdf((k + 0.5) / 256.0) for k in range(256)])
    return (q / q.std()).astype(np.float32)


_NORMAL_LUT = _normal_lut()


@lru_cache(maxsize=2)
def _scene_cached(config_json: str, seed: int) -> Scene:
    return build_scene(RenderedConfig.model_validate_json(config_json), seed)


def scene_for(config: RenderedConfig, seed: int) -> Scene:
    """The (process-wide cached) scene of a config and seed."""
    return _scene_cached(config.model_dump_json(), int(seed))


class RenderedFrontEnd:
    """Renders the UAV's camera image from its true pose, extracts ORB, quantises keypoints."""

    def __init__(self, camera: Camera, config: RenderedConfig, seed: int, *, n_features: int | None = None,
                 scene: Scene | None = None) -> None:
        self.camera, self.config, self.seed = camera, config, int(seed)
        if config.cv_threads:
            cv2.setNumThreads(config.cv_threads)  # process-wide; the agent's own choice (RenderedConfig.cv_threads)
        self.scene = scene if scene is not None else scene_for(config, seed)
        self.renderer = Renderer(self.scene, camera, config)
        self.extractor = OrbExtractor.from_config(config, n_features)

    def _photometric(self, img: np.ndarray, uav_id: int, period: int) -> np.ndarray:
        """Exposure gain/offset per UAV, optional blur, pixel noise per (UAV, period); float image -> uint8.

        The noise is Gaussian quantised to 256 levels: one uniform byte per pixel through the
        inverse normal CDF (truncated at ±2.9σ, rescaled to unit variance) — a tenth of the
        cost of drawing float normals, and indistinguishable at σ of a few grey levels."""
        cfg = self.config
        g = rng_for(self.seed, "camera-exposure", uav_id)
        gain = 1.0 + g.uniform(-cfg.exposure_spread, cfg.exposure_spread)
        offset = g.uniform(-cfg.brightness_spread, cfg.brightness_spread)
        img = np.asarray(img, np.float32)
        if cfg.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), cfg.blur_sigma_px)
        if cfg.noise_sigma > 0:
            g = rng_for(self.seed, "camera-noise", uav_id, period)
            b = np.frombuffer(g.bytes(img.size), np.uint8).reshape(img.shape)  # raw bytes: 4x cheaper than integers()
            noise = cv2.LUT(b, _NORMAL_LUT * np.float32(cfg.noise_sigma))
            # gain * img + noise + offset, quantised in one pass (noise after the gain: sensor read noise)
            return cv2.addWeighted(img, float(gain), noise, 1.0, float(offset) + 0.0, dtype=cv2.CV_8U)
        return cv2.addWeighted(img, float(gain), img, 0.0, float(offset) + 0.0, dtype=cv2.CV_8U)

    def render(self, uav_id: int, T_wb: Pose, period: int, *, with_depth: bool = False):
        """The UAV's camera image (uint8, H×W) as its ORB sees it; with ``with_depth`` also the depth (m, inf = sky)."""
        img, depth = self.renderer.render_float(T_wb, with_depth=with_depth)
        img = self._photometric(img, uav_id, period)
        return (img, depth) if with_depth else img

    def features(self, uav_id: int, T_wb: Pose, period: int) -> Features:
        """ORB features of the UAV's view at its true pose (FrontEnd protocol)."""
        return self.extractor.extract(self.render(uav_id, T_wb, period))


def true_overlap(camera: Camera, T_wb_i: Pose, depth_i: np.ndarray, T_wb_j: Pose, depth_j: np.ndarray,
                 step_px: int = 8, rel_tol: float = 0.03) -> float:
    """Fraction of image i's scene pixels (not sky) that are visible, unoccluded, in image j:
    :func:`seen_in` on a grid of i's pixels."""
    H, W = depth_i.shape
    vv, uu = np.mgrid[step_px // 2 : H : step_px, step_px // 2 : W : step_px]
    scene = np.isfinite(depth_i[vv, uu])
    if not scene.any():
        return 0.0
    uv = np.column_stack([uu[scene], vv[scene]]).astype(float)
    return float(seen_in(camera, T_wb_i, depth_i, uv, T_wb_j, depth_j, rel_tol).mean())


def seen_in(camera: Camera, T_wb_i: Pose, depth_i: np.ndarray, uv: np.ndarray, T_wb_j: Pose, depth_j: np.ndarray,
            rel_tol: float = 0.03) -> np.ndarray:
    """Which of image i's pixels ``uv`` (n, 2) show scene points that image j sees, unoccluded.

    Ground truth from the depth buffers (:func:`reproject`): a pixel counts when its scene point
    lands inside j in front of it with j's depth agreeing within ``rel_tol`` (so a point hidden
    behind a building in j does not count); sky pixels of i never count."""
    uvj, zj, ok = reproject(camera, T_wb_i, depth_i, uv, T_wb_j)
    H, W = depth_j.shape
    inside = ok & camera.in_image(uvj)
    ui = np.clip(np.round(uvj[:, 0]).astype(int), 0, W - 1)
    vi = np.clip(np.round(uvj[:, 1]).astype(int), 0, H - 1)
    dj = depth_j[vi, ui]
    return inside & np.isfinite(dj) & (np.abs(dj - zj) <= rel_tol * zj + 0.5)


def reproject(camera: Camera, T_wb_i: Pose, depth_i: np.ndarray, uv: np.ndarray,
              T_wb_j: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Image i's pixels ``uv`` (n, 2), lifted to 3-D at their depth in i and projected into camera
    j: their pixels in j (n, 2), their depths in j (n,), and which are scene points (not sky) in
    front of j; the other rows' pixels are meaningless (-1)."""
    H, W = depth_i.shape
    z = depth_i[np.clip(np.round(uv[:, 1]).astype(int), 0, H - 1), np.clip(np.round(uv[:, 0]).astype(int), 0, W - 1)]
    scene = np.isfinite(z)
    z = np.where(scene, z, 1.0).astype(float)
    u, v = uv[:, 0].astype(float), uv[:, 1].astype(float)
    p_c = np.column_stack([(u - camera.cx) / camera.fx * z, (v - camera.cy) / camera.fy * z, z])
    q_c = camera.world_to_camera(T_wb_j, T_wb_i.compose(camera.T_bc).apply(p_c))
    front = q_c[:, 2] > 1e-3
    uvj = np.full((len(q_c), 2), -1.0)
    uvj[front] = camera.project(q_c[front])
    return uvj, q_c[:, 2], scene & front
