"""Matching and geometric verification of two feature sets (OpenCV).

Returns the pose of camera j in camera i's frame: rotation R_ci_cj and the unit
direction from camera i's centre to camera j's, in camera i's frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from uavrel.sensors.frontend import Features

#: Fixed RNG seed for RANSAC so every node that verifies the same pair gets the same edge.
RANSAC_SEED = 12345


@dataclass(frozen=True)
class RelPoseCam:
    R_ci_cj: np.ndarray
    t_dir_ci: np.ndarray
    inliers: int
    matches: int
    model: str


def match(feat_i: Features, feat_j: Features) -> np.ndarray:
    """Cross-checked brute-force Hamming matches as an (m, 2) index array."""
    if len(feat_i) == 0 or len(feat_j) == 0:
        return np.zeros((0, 2), dtype=int)
    bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    ms = bf.match(feat_i.descriptors, feat_j.descriptors)
    return np.array([[m.queryIdx, m.trainIdx] for m in ms], dtype=int).reshape(-1, 2)


def estimate_relative_pose(feat_i: Features, feat_j: Features, K: np.ndarray, min_inliers: int = 15) -> RelPoseCam | None:
    """Essential-matrix RANSAC + pose recovery; None when fewer than ``min_inliers`` survive."""
    pairs = match(feat_i, feat_j)
    if len(pairs) < max(min_inliers, 5):
        return None
    p_i = feat_i.keypoints_px[pairs[:, 0]].astype(np.float64)
    p_j = feat_j.keypoints_px[pairs[:, 1]].astype(np.float64)
    cv2.setRNGSeed(RANSAC_SEED)
    E, mask = cv2.findEssentialMat(p_i, p_j, K, method=cv2.RANSAC, prob=0.999, threshold=1.0)
    if E is None or E.shape != (3, 3):
        return None
    n, R, t, mask2 = cv2.recoverPose(E, p_i, p_j, K, mask=mask)
    if n < min_inliers:
        return None
    # recoverPose gives x_j = R x_i + t: camera j's pose in camera i is (R^T, -R^T t).
    R_ci_cj = R.T
    t_dir = (-R.T @ t).ravel()
    return RelPoseCam(R_ci_cj, t_dir / np.linalg.norm(t_dir), int(n), len(pairs), "E")
