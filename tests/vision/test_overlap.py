"""Ground-truth overlap from depth buffers (``seen_in``, ``true_overlap``): the figures the vision
bench scores edges and shareable features by."""

from __future__ import annotations

import numpy as np

from uavrel.lie import Pose, R_from_ypr
from uavrel.vision.rendered import seen_in, true_overlap


def _pose(x: float, yaw_deg: float = 0.0) -> Pose:
    return Pose(R_from_ypr(np.radians(yaw_deg), 0.0, 0.0), np.array([x, 0.0, 100.0]))


def test_a_view_sees_itself_and_a_turned_away_view_sees_nothing(front_end, camera) -> None:
    T = _pose(0.0)
    depth = front_end.render(1, T, 0, with_depth=True)[1]
    assert true_overlap(camera, T, depth, T, depth) == 1.0
    back = _pose(0.0, 180.0)
    depth_back = front_end.render(2, back, 0, with_depth=True)[1]
    assert true_overlap(camera, T, depth, back, depth_back) == 0.0


def test_pixels_are_seen_where_they_project_inside_the_other_view(front_end, camera) -> None:
    Ti, Tj = _pose(0.0), _pose(60.0)                     # j 60 m along i's heading
    di, dj = (front_end.render(k, T, 0, with_depth=True)[1] for k, T in ((1, Ti), (2, Tj)))
    H, W = di.shape
    vv, uu = np.mgrid[5:H:10, 5:W:10]
    uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
    seen = seen_in(camera, Ti, di, uv, Tj, dj)
    z = di[vv.ravel(), uu.ravel()]
    assert not seen[~np.isfinite(z)].any()             # sky is never shared
    assert 0.0 < seen.mean() < 1.0
    # the ground right under i's image bottom is behind j (j flew past it); the far ground ahead is shared
    bottom, far = uv[:, 1] > H - 40, np.isfinite(z) & (uv[:, 1] < H / 2)
    assert seen[bottom].mean() < 0.05 and seen[far].mean() > 0.5
