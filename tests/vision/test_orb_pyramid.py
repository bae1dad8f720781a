"""ORB keypoints in level-0 pixel coordinates: the same physical point found in an image and in
its 180-degree rotation must map to the same place at every pyramid level."""

from __future__ import annotations

import cv2
import numpy as np

from uavrel.vision.orb import OrbExtractor, level0_positions


def test_keypoints_of_an_image_and_its_rotation_agree_at_every_level() -> None:
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur((rng.random((540, 960)) * 255).astype(np.uint8), (0, 0), 2.0)
    img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)
    ex = OrbExtractor(2000, scale_factor=1.2, n_levels=6, fast_threshold=20, oversample=1.0, fast_score=True)
    flipped = np.ascontiguousarray(img[::-1, ::-1])
    k1, d1 = ex.orb.detectAndCompute(img, None)
    k2, d2 = ex.orb.detectAndCompute(flipped, None)
    p1 = level0_positions(k1, img.shape, 1.2)
    p2 = level0_positions(k2, img.shape, 1.2)
    nominal1 = np.array([k.pt for k in k1])
    nominal2 = np.array([k.pt for k in k2])
    gaps: dict[int, list] = {}
    raw: dict[int, list] = {}
    for m in cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d1, d2):
        a, b = m.queryIdx, m.trainIdx
        if k1[a].octave != k2[b].octave:
            continue
        back = np.array([959.0, 539.0]) - p2[b]
        if np.linalg.norm(p1[a] - back) < 3.0:
            gaps.setdefault(k1[a].octave, []).append(p1[a] - back)
            raw.setdefault(k1[a].octave, []).append(nominal1[a] - (np.array([959.0, 539.0]) - nominal2[b]))
    assert len(gaps) >= 5
    for lvl, g in gaps.items():
        assert len(g) > 50 and np.abs(np.mean(g, axis=0)).max() < 0.02, (lvl, np.mean(g, axis=0))
    # the nominal positions are biased (this is what the correction removes)
    assert np.abs(np.mean(raw[3], axis=0)).max() > 0.5
