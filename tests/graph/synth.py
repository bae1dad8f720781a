"""Small seeded synthetic pose graphs for the factor and solver tests (not a sensor model)."""

from __future__ import annotations

import numpy as np

from uavrel.camera import Camera, mounting
from uavrel.graph.measurements import CommonView, Detection, MeasurementSet, Range
from uavrel.lie import Pose, R_from_ypr, so3_exp

CAMERA = Camera(480.0, 480.0, 480.0, 270.0, 960, 540, mounting(pitch_down_deg=5.0, t_m=(0.1, 0.0, 0.05)))


def random_poses(rng: np.random.Generator, n: int, box_m: float = 30.0) -> dict[int, Pose]:
    """Poses 1..n in a box, random yaw, small roll/pitch; UAV 1 at the origin."""
    poses = {}
    for i in range(1, n + 1):
        R = R_from_ypr(rng.uniform(-np.pi, np.pi), rng.normal(0, 0.1), rng.normal(0, 0.1))
        t = rng.uniform(-box_m / 2, box_m / 2, 3) * np.array([1, 1, 0.3])
        poses[i] = Pose(R, t)
    return poses


def point_at(rng: np.random.Generator, poses: dict[int, Pose], i: int, j: int, dist_m: float) -> None:
    """Move UAV j in front of UAV i's camera so that i detects j."""
    Ti = poses[i].compose(CAMERA.T_bc)
    dirc = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.25, 0.25), 1.0])
    p_w = Ti.apply(dirc / np.linalg.norm(dirc) * dist_m)
    poses[j] = Pose(poses[j].R, p_w)


def measure(
    rng: np.random.Generator, truth: dict[int, Pose], cv_pairs: list[tuple[int, int]], *,
    range_limit_m: float = 100.0, sigma_m: float = 0.1, sigma_px: float = 2.0,
    sigma_rot_rad: float = np.radians(1.0), sigma_dir_rad: float = np.radians(2.0), noise: bool = True,
) -> MeasurementSet:
    """Ranges within the limit, detections of UAVs in view, common views on ``cv_pairs``."""
    k = 1.0 if noise else 0.0
    ids = sorted(truth)
    ms = MeasurementSet()
    for a, i in enumerate(ids):
        for j in ids[a + 1:]:
            d = float(np.linalg.norm(truth[i].t - truth[j].t))
            if d <= range_limit_m:
                ms.ranges.append(Range(i, j, d + k * rng.normal(0, sigma_m), sigma_m))
    for i in ids:
        for j in ids:
            if i == j:
                continue
            p_c = CAMERA.world_to_camera(truth[i], truth[j].t)
            if p_c[2] < 2.0:
                continue
            uv = CAMERA.project(p_c)
            if CAMERA.in_image(uv)[0]:
                u = uv[0] + k * rng.normal(0, sigma_px, 2)
                ms.detections.append(Detection(i, j, (float(u[0]), float(u[1])), sigma_px))
    for i, j in cv_pairs:
        Rij = truth[i].R.T @ truth[j].R @ so3_exp(k * rng.normal(0, sigma_rot_rad, 3))
        dvec = truth[i].R.T @ (truth[j].t - truth[i].t)
        d = float(np.linalg.norm(dvec))
        tdir = so3_exp(k * rng.normal(0, sigma_dir_rad, 3)) @ (dvec / d)
        ms.common_views.append(CommonView(i, j, Rij, tdir, d + k * rng.normal(0, sigma_m), sigma_rot_rad,
                                          sigma_dir_rad, sigma_m, 40))
    return ms


def perturb(rng: np.random.Generator, poses: dict[int, Pose], ids, rot_rad: float, t_m: float) -> dict[int, Pose]:
    out = dict(poses)
    for i in ids:
        out[i] = Pose(poses[i].R @ so3_exp(rng.normal(0, rot_rad, 3)), poses[i].t + rng.normal(0, t_m, 3))
    return out


def scene(seed: int, n: int = 6, n_cv: int = 5, n_seen: int = 4, noise: bool = True, cv_chain: bool = False):
    """(truth, measurements): n UAVs, a few forced detections, ``n_cv`` random common-view pairs
    (plus the chain 1-2, 2-3, ... if ``cv_chain``, which makes every pose observable)."""
    rng = np.random.default_rng(seed)
    truth = random_poses(rng, n)
    for _ in range(n_seen):
        i, j = rng.choice(np.arange(1, n + 1), 2, replace=False)
        point_at(rng, truth, int(i), int(j), rng.uniform(5, 25))
    pairs = {(i, i + 1) for i in range(1, n)} if cv_chain else set()
    n_cv += len(pairs)
    while len(pairs) < min(n_cv, n * (n - 1) // 2):
        i, j = rng.choice(np.arange(1, n + 1), 2, replace=False)
        pairs.add((int(i), int(j)))
    return truth, measure(rng, truth, sorted(pairs), noise=noise)
