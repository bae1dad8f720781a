"""Object detection of other UAVs (eq. 2, corrected): the detected UAV's centre in the image.

A UAV j is detected by i if its centre lies in front of i's camera, within the detection
range and inside the image (minus a margin), and the seeded miss draw does not fire; a detection
made is then lost with probability ``dropout`` (its own seeded stream, so the noise of the kept
detections does not depend on the rate).
The detector returns j's id (the paper's ID embedding) and the pixel with Gaussian noise.
"""

from __future__ import annotations

import numpy as np

from uavrel.camera import Camera
from uavrel.graph.measurements import Detection
from uavrel.lie import Pose
from uavrel.rng import rng_for, uniform_for
from uavrel.scenario import DetectionConfig


def detections_of(
    cfg: DetectionConfig, camera: Camera, seed: int, period: int, uav: int, poses: dict[int, Pose]
) -> list[Detection]:
    """Every detection UAV ``uav`` makes of the others."""
    if not cfg.enabled:
        return []
    out = []
    T = poses[uav]
    for j, Tj in sorted(poses.items()):
        if j == uav:
            continue
        p_c = camera.world_to_camera(T, Tj.t)
        if p_c[2] < cfg.min_depth_m or np.linalg.norm(p_c) > cfg.range_m:
            continue
        uv = camera.project(p_c)[0]
        if not camera.in_image(uv, cfg.margin_px)[0]:
            continue
        rng = rng_for(seed, "detection", period, uav, j)
        if rng.random() < cfg.miss_rate:
            continue
        u = uv + rng.normal(0.0, cfg.sigma_px, size=2)
        if cfg.dropout > 0.0 and uniform_for(seed, "detection_dropout", period, uav, j) < cfg.dropout:
            continue
        out.append(Detection(uav, j, (float(u[0]), float(u[1])), cfg.sigma_px))
    return out
