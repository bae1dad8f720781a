"""The renderer's speed shortcuts give what the plain formulation gives: pixel lists, tile reach and
whole-period sampling with reduced coordinates."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from uavrel.vision.render import _nonzero, _reach_tiles


@pytest.mark.parametrize("density", [0.0, 0.001, 0.3])
def test_nonzero_matches_numpy_in_row_major_order(density: float) -> None:
    rng = np.random.default_rng(3)
    full = (rng.random((60, 90)) < density).astype(np.uint8)
    for m in (full, full[5:50, 7:80]):  # also a strided view, as the renderer passes
        yy, xx = _nonzero(m)
        ry, rx = np.nonzero(m)
        assert np.array_equal(yy, ry) and np.array_equal(xx, rx)


def _reach_brute(u, v, n, tx0, ty0, gw, gh, wrap):
    grid = np.zeros((gh, gw), bool)
    for du in (-2.0, 2.0):
        for dv in (-2.0, 2.0):
            i = np.floor((v + dv) / n).astype(np.int64) - ty0
            j = np.floor((u + du) / n).astype(np.int64) - tx0
            if wrap:
                i, j = i % gh, j % gw
            grid[i, j] = True
    return np.nonzero(grid)


@pytest.mark.parametrize("wrap", [False, True])
def test_reach_tiles_marks_every_corner_of_every_sample(wrap: bool) -> None:
    rng = np.random.default_rng(4)
    n = 128
    for _ in range(20):
        u = rng.uniform(-300.0, 900.0, 400).astype(np.float32)
        v = rng.uniform(40.0, 700.0, 400).astype(np.float32)
        u[:50] = np.round(u[:50] / n) * n + rng.uniform(-2.5, 2.5, 50).astype(np.float32)  # at tile edges
        if wrap:
            tx0 = ty0 = 0
            gw = gh = 4
        else:
            x0, y0 = int(np.floor(u.min())) - 2, int(np.floor(v.min())) - 2
            x1, y1 = int(np.floor(u.max())) + 3, int(np.floor(v.max())) + 3
            tx0, ty0 = x0 // n, y0 // n
            gw, gh = x1 // n - tx0 + 1, y1 // n - ty0 + 1
        got = _reach_tiles(u, v, n, tx0, ty0, gw, gh, wrap=wrap)
        want = _reach_brute(u, v, n, tx0, ty0, gw, gh, wrap)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_whole_period_sampling_with_reduced_coordinates_is_the_wrapped_sample() -> None:
    # The renderer reduces coordinates spanning several periods into [0, P) before cv2.remap (off its
    # slow border path); for a power-of-two period that is exact, so the sample is the wrapped one.
    rng = np.random.default_rng(5)
    P = 256
    tex = rng.integers(0, 256, (P, P), dtype=np.uint8)
    yy, xx = np.mgrid[0:120, 0:200].astype(np.float32)
    mx = (xx * 3.7 - yy * 1.3 - 311.23).astype(np.float32)
    my = (xx * 0.9 + yy * 2.9 + 517.61).astype(np.float32)
    want = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    for m in (mx, my):
        m -= np.floor(m * np.float32(1.0 / P)) * np.float32(P)
    assert mx.min() >= 0 and mx.max() < P and my.min() >= 0 and my.max() < P
    got = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    assert np.array_equal(got, want)
