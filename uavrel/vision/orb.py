"""ORB extraction (OpenCV) with an even spatial spread, into quantised :class:`Features`.

This is the one module of the front end that calls cv2's feature API, so the rest
sees only :class:`Features`. Keypoints are detected at ``oversample × n_features``,
then kept by response per grid cell (as ORB-SLAM distributes its features) so a
bright corner of the image cannot take the whole budget, which would leave a
neighbour with little common support. Keypoints are quantised to the wire grid
*after* the descriptors are computed (≤ 1/16 px shift), so the codec round trip is
exact and every node matching the same pair sees identical arrays.
"""

from __future__ import annotations

import cv2
import numpy as np

from uavrel.sensors.frontend import Features, quantise_keypoints
from uavrel.vision.config import RenderedConfig


class OrbExtractor:
    """Configured ORB detector + descriptor (one per process; cv2 objects are not picklable)."""

    def __init__(self, n_features: int = 1000, *, scale_factor: float = 1.2, n_levels: int = 8,
                 fast_threshold: int = 12, oversample: float = 2.0, grid_cells: tuple[int, int] = (8, 6),
                 fast_score: bool = False) -> None:
        self.n_features = int(n_features)
        self.scale_factor = float(scale_factor)
        self.oversample = float(oversample)
        self.grid_cells = grid_cells
        self.orb = cv2.ORB_create(
            nfeatures=int(np.ceil(n_features * oversample)), scaleFactor=scale_factor, nlevels=n_levels,
            edgeThreshold=31, patchSize=31, fastThreshold=fast_threshold,
            scoreType=cv2.ORB_FAST_SCORE if fast_score else cv2.ORB_HARRIS_SCORE,
        )

    @classmethod
    def from_config(cls, cfg: RenderedConfig, n_features: int | None = None) -> "OrbExtractor":
        return cls(n_features or cfg.n_features, scale_factor=cfg.orb_scale_factor, n_levels=cfg.orb_levels,
                   fast_threshold=cfg.orb_fast_threshold, oversample=cfg.orb_oversample, grid_cells=cfg.grid_cells,
                   fast_score=cfg.orb_score == "fast")

    def _select(self, kps: list, shape: tuple[int, int]) -> list:
        """Keep n_features keypoints spread over a grid: per-cell quota by response, then the best leftovers."""
        n = self.n_features
        if len(kps) <= n:
            return list(kps)
        H, W = shape
        gx, gy = self.grid_cells
        pts = np.array([k.pt for k in kps])
        resp = np.array([k.response for k in kps])
        cell = (np.minimum((pts[:, 1] * gy / H).astype(int), gy - 1) * gx
                + np.minimum((pts[:, 0] * gx / W).astype(int), gx - 1))
        order = np.lexsort((-resp, cell))  # by cell, best first within a cell
        rank = np.empty(len(kps), int)
        sorted_cells = cell[order]
        starts = np.searchsorted(sorted_cells, sorted_cells, side="left")
        rank[order] = np.arange(len(kps)) - starts
        quota = max(1, n // (gx * gy))
        first = np.nonzero(rank < quota)[0]
        if len(first) >= n:
            chosen = first[np.argsort(-resp[first], kind="stable")[:n]]
        else:
            rest = np.nonzero(rank >= quota)[0]
            rest = rest[np.argsort(-resp[rest], kind="stable")[: n - len(first)]]
            chosen = np.concatenate([first, rest])
        return [kps[i] for i in np.sort(chosen)]

    def extract(self, image: np.ndarray, mask: np.ndarray | None = None) -> Features:
        """Grey uint8 image -> Features (keypoints quantised, descriptors (n,32) uint8)."""
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if self.oversample <= 1.0:
            kps, desc = self.orb.detectAndCompute(image, mask)  # one pyramid, no spatial re-selection
        else:
            kps = self.orb.detect(image, mask)
            kps = self._select(kps, image.shape[:2])
            kps, desc = self.orb.compute(image, kps)
        if desc is None or not kps:
            return Features(np.zeros((0, 2), np.float32), np.zeros((0, 32), np.uint8))
        uv = quantise_keypoints(level0_positions(kps, image.shape[:2], self.scale_factor))
        order = np.lexsort((uv[:, 0], uv[:, 1]))  # by row then column: the codec's compact form
        resp = np.array([k.response for k in kps], dtype=np.float32)
        return Features(np.ascontiguousarray(uv[order]), np.ascontiguousarray(desc[order], dtype=np.uint8),
                        response=np.ascontiguousarray(resp[order]))


def level0_positions(kps: list, shape: tuple[int, int], scale_factor: float) -> np.ndarray:
    """Keypoint positions in level-0 pixel coordinates (pixel centres at integers), (n, 2).

    OpenCV's ORB reports a level-l keypoint as its level position times the nominal scale
    s_l = scale_factor^l, but level l is the image resized to (round(W / s_l), round(H / s_l))
    with pixel-centre-preserving interpolation, whose exact map to level 0 is
    x0 = (x_l + 0.5) W / W_l - 0.5. The nominal one is off by up to ~1 px, mostly vertically at
    540 rows, the same way in every image: measured on rendered sparse-100, it tilted the
    common-view translation directions by 0.18 deg about the pitch axis on average (6 standard
    errors), which compounds along the chains of a large formation.
    """
    h, w = shape
    pt = np.array([k.pt for k in kps], dtype=np.float64).reshape(-1, 2)
    octave = np.array([k.octave for k in kps], dtype=np.int64)
    out = pt.copy()
    for lvl in np.unique(octave):
        if lvl <= 0:
            continue
        s = float(np.float32(scale_factor ** float(lvl)))      # OpenCV's float layer scale
        wl, hl = round(np.float32(w) / np.float32(s)), round(np.float32(h) / np.float32(s))
        sel = octave == lvl
        out[sel, 0] = (pt[sel, 0] / s + 0.5) * w / wl - 0.5
        out[sel, 1] = (pt[sel, 1] / s + 0.5) * h / hl - 0.5
    return out

