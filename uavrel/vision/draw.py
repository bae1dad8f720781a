"""Debug pictures for --save-images: a UAV's view, and the matches of a common-view edge (Fig. 3)."""

from __future__ import annotations

import cv2
import numpy as np

from uavrel.sensors.frontend import Features


def draw_features(image: np.ndarray, feat: Features) -> np.ndarray:
    """The image in colour with its keypoints as small circles."""
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    for u, v in np.round(feat.keypoints_px).astype(int):
        cv2.circle(out, (int(u), int(v)), 2, (0, 0, 255), 1, cv2.LINE_AA)
    return out


def draw_matches(img_i: np.ndarray, img_j: np.ndarray, feat_i: Features, feat_j: Features, pairs: np.ndarray,
                 inlier_mask: np.ndarray | None = None, max_lines: int = 300) -> np.ndarray:
    """Side-by-side images; inlier matches in green, rejected matches in faint red."""
    a = cv2.cvtColor(img_i, cv2.COLOR_GRAY2BGR) if img_i.ndim == 2 else img_i.copy()
    b = cv2.cvtColor(img_j, cv2.COLOR_GRAY2BGR) if img_j.ndim == 2 else img_j.copy()
    h = max(a.shape[0], b.shape[0])
    canvas = np.zeros((h, a.shape[1] + b.shape[1], 3), np.uint8)
    canvas[: a.shape[0], : a.shape[1]] = a
    canvas[: b.shape[0], a.shape[1]:] = b
    if len(pairs) == 0:
        return canvas
    mask = inlier_mask if inlier_mask is not None and len(inlier_mask) == len(pairs) else np.zeros(len(pairs), bool)
    rng = np.random.default_rng(0)
    idx = np.arange(len(pairs))
    if len(idx) > max_lines:
        idx = np.sort(rng.choice(idx, max_lines, replace=False))
    off = np.array([a.shape[1], 0])
    for k in idx:
        p = tuple(int(x) for x in np.round(feat_i.keypoints_px[pairs[k, 0]]))
        q = tuple(int(x) for x in np.round(feat_j.keypoints_px[pairs[k, 1]] + off))
        colour = (0, 200, 0) if mask[k] else (60, 60, 160)
        cv2.line(canvas, p, q, colour, 1, cv2.LINE_AA)
        cv2.circle(canvas, p, 3, colour, 1, cv2.LINE_AA)
        cv2.circle(canvas, q, 3, colour, 1, cv2.LINE_AA)
    return canvas
