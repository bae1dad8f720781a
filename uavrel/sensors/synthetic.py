"""The synthetic common-view front end: seeded 3-D landmarks with 256-bit descriptors.

Each landmark has a random binary descriptor; a camera "extracts" the landmarks in its
field of view (up to ``max_depth_m``), with pixel noise and independent descriptor bit
flips, plus a fraction of outlier features with random pixels and descriptors. The
features then go through the same OpenCV matching and verification as real ORB data.
"""

from __future__ import annotations

import numpy as np

from uavrel.camera import Camera
from uavrel.lie import Pose
from uavrel.rng import rng_for
from uavrel.scenario import Scenario
from uavrel.sensors.frontend import Features, quantise_keypoints


class SyntheticFrontEnd:
    """Landmark field over the formation area; :meth:`features` is a pure function of its inputs."""

    def __init__(self, scenario: Scenario, camera: Camera, extent_xy_m: tuple[float, float, float, float]) -> None:
        cfg = scenario.sensors.common_view.synthetic
        self.cfg = cfg
        self.camera = camera
        self.n_features = scenario.sensors.common_view.n_features
        self.seed = scenario.seed
        x0, x1, y0, y1 = extent_xy_m
        x0, y0, x1, y1 = x0 - cfg.margin_m, y0 - cfg.margin_m, x1 + cfg.margin_m, y1 + cfg.margin_m
        n = int(cfg.density_per_m2 * (x1 - x0) * (y1 - y0))
        rng = rng_for(scenario.seed, "landmarks")
        self.points = np.column_stack(
            [rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), rng.uniform(0.0, cfg.height_m, n)]
        )
        self.descriptors = rng.integers(0, 256, size=(n, 32), dtype=np.uint8)

    def features(self, uav_id: int, T_wb: Pose, period: int) -> Features:
        cam, cfg = self.camera, self.cfg
        p_c = cam.world_to_camera(T_wb, self.points)
        front = (p_c[:, 2] > 1.0) & (np.linalg.norm(p_c, axis=1) < cfg.max_depth_m)
        idx = np.flatnonzero(front)
        uv = cam.project(p_c[idx]) if len(idx) else np.zeros((0, 2))
        keep = cam.in_image(uv, margin_px=2.0)
        idx, uv = idx[keep], uv[keep]
        rng = rng_for(self.seed, "synthetic-view", period, uav_id)
        n_in = min(len(idx), int(round(self.n_features * (1.0 - cfg.outlier_fraction))))
        pick = np.sort(rng.choice(len(idx), size=n_in, replace=False)) if n_in else np.zeros(0, dtype=int)
        idx, uv = idx[pick], uv[pick]
        uv = uv + rng.normal(0.0, cfg.pixel_sigma_px, size=uv.shape)
        flips = np.packbits(rng.random((len(idx), 256)) < cfg.bit_flip_prob, axis=1)
        desc = self.descriptors[idx] ^ flips
        n_out = int(round(n_in * cfg.outlier_fraction / max(1e-9, 1.0 - cfg.outlier_fraction)))
        uv_out = rng.uniform([0.0, 0.0], [cam.width - 1.0, cam.height - 1.0], size=(n_out, 2))
        desc_out = rng.integers(0, 256, size=(n_out, 32), dtype=np.uint8)
        uv_all = np.vstack([uv, uv_out])
        desc_all = np.vstack([desc, desc_out])
        order = rng.permutation(len(uv_all))
        uv_all = np.clip(uv_all[order], 0.0, [cam.width - 1.0, cam.height - 1.0])
        return Features(quantise_keypoints(uv_all), np.ascontiguousarray(desc_all[order]))
