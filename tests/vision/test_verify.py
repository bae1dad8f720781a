"""Matching and verification on rendered pairs with known relative pose, and on real photographs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from uavrel.lie import Pose, R_from_ypr, geodesic_deg
from uavrel.vision.codec import decode_features, encode_features
from uavrel.vision.orb import OrbExtractor
from uavrel.vision.realviews import middlebury_set, relative_pose, strecha_set
from uavrel.vision.verify import VerifyDebug, estimate_relative_pose


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real-views"


def _truth(camera, Ti, Tj):
    rel = Ti.compose(camera.T_bc).inverse().compose(Tj.compose(camera.T_bc))
    return rel.R, rel.t / np.linalg.norm(rel.t)


@pytest.mark.parametrize("dx,dy,dz,dyaw", [(30.0, 10.0, 0.0, 0.15), (-20.0, 35.0, 10.0, -0.3)])
def test_rendered_pair_gives_the_true_relative_pose(front_end, camera, dx, dy, dz, dyaw) -> None:
    Ti = Pose(R_from_ypr(0.5, 0.01, 0.0), np.array([0.0, 0.0, 55.0]))
    Tj = Pose(R_from_ypr(0.5 + dyaw, 0.0, 0.02), np.array([dx, dy, 55.0 + dz]))
    fi = decode_features(encode_features(front_end.features(1, Ti, 0)))
    fj = decode_features(encode_features(front_end.features(2, Tj, 0)))
    res = estimate_relative_pose(fi, fj, camera.K)
    assert res is not None
    R, t = _truth(camera, Ti, Tj)
    assert geodesic_deg(res.R_ci_cj, R) < 1.0
    assert angle_deg(res.t_dir_ci, t) < 3.0
    assert res.inliers >= 15 and res.matches >= res.inliers
    # Deterministic, and the reverse order gives exactly the inverse edge.
    again = estimate_relative_pose(fi, fj, camera.K)
    assert np.array_equal(again.R_ci_cj, res.R_ci_cj) and np.array_equal(again.t_dir_ci, res.t_dir_ci)
    back = estimate_relative_pose(fj, fi, camera.K)
    assert np.allclose(back.R_ci_cj, res.R_ci_cj.T, atol=1e-12)
    assert np.allclose(back.t_dir_ci, -(res.R_ci_cj.T @ res.t_dir_ci), atol=1e-12)


def test_pair_without_overlap_gives_no_edge(front_end, camera) -> None:
    Ti = Pose(R_from_ypr(0.0, 0.0, 0.0), np.array([0.0, 0.0, 50.0]))
    Tj = Pose(R_from_ypr(np.pi, 0.0, 0.0), np.array([-60.0, 0.0, 50.0]))  # back to back, 60 m apart
    dbg = VerifyDebug()
    assert estimate_relative_pose(front_end.features(1, Ti, 0), front_end.features(2, Tj, 0), camera.K, debug=dbg) is None
    assert dbg.reason


def test_random_features_give_no_edge(camera) -> None:
    from uavrel.sensors.frontend import Features, quantise_keypoints
    rng = np.random.default_rng(5)
    f = [Features(quantise_keypoints(rng.uniform([0, 0], [960, 540], (800, 2))),
                  rng.integers(0, 256, (800, 32), dtype=np.uint8)) for _ in range(2)]
    assert estimate_relative_pose(f[0], f[1], camera.K) is None
    empty = Features(np.zeros((0, 2), np.float32), np.zeros((0, 32), np.uint8))
    assert estimate_relative_pose(empty, f[1], camera.K) is None


@pytest.mark.skipif(not REAL.exists(), reason="real-views data not present")
def test_real_photographs_fountain_pair() -> None:
    views = strecha_set(REAL / "strecha-fountain-P11")
    ext = OrbExtractor(1500)
    fi, fj = (ext.extract(cv2.imread(str(v.image), cv2.IMREAD_GRAYSCALE)) for v in views[3:5])
    res = estimate_relative_pose(fi, fj, views[3].K)
    assert res is not None
    R, t = relative_pose(views[3], views[4])
    assert geodesic_deg(res.R_ci_cj, R) < 1.0
    assert angle_deg(res.t_dir_ci, t) < 3.0


@pytest.mark.skipif(not REAL.exists(), reason="real-views data not present")
def test_real_view_conventions() -> None:
    temple = middlebury_set(REAL / "middlebury-templeRing")
    assert len(temple) == 15
    R, _ = relative_pose(temple[0], temple[1])
    assert geodesic_deg(np.eye(3), R) == pytest.approx(7.66, abs=0.05)
    fountain = strecha_set(REAL / "strecha-fountain-P11")
    assert len(fountain) == 11 and fountain[0].K[0, 0] == pytest.approx(1379.74, abs=0.01)


def test_gravity_hints_keep_the_true_pose_and_reject_a_wrong_up(front_end, camera) -> None:
    Ti = Pose(R_from_ypr(0.5, 0.01, 0.0), np.array([0.0, 0.0, 55.0]))
    Tj = Pose(R_from_ypr(0.6, 0.0, 0.02), np.array([30.0, 10.0, 55.0]))
    fi, fj = front_end.features(1, Ti, 0), front_end.features(2, Tj, 0)
    up = np.array([0.0, 0.0, 1.0])
    up_i = Ti.compose(camera.T_bc).R.T @ up
    up_j = Tj.compose(camera.T_bc).R.T @ up
    res = estimate_relative_pose(fi, fj, camera.K, up_ci=up_i, up_cj=up_j)
    assert res is not None
    R, _ = _truth(camera, Ti, Tj)
    assert geodesic_deg(res.R_ci_cj, R) < 1.0
    tilted = R_from_ypr(0.0, 0.3, 0.0) @ up_j  # 17 degrees off: no candidate agrees
    assert estimate_relative_pose(fi, fj, camera.K, up_ci=up_i, up_cj=tilted) is None


def test_match_equals_brute_force_reference() -> None:
    """match_ratios (cv2.batchDistance) against a numpy Hamming reference: ratio test, ceiling, one-to-one."""
    from uavrel.sensors.frontend import Features
    from uavrel.vision.verify import match_ratios
    rng = np.random.default_rng(11)
    d_i = rng.integers(0, 256, (300, 32), dtype=np.uint8)
    d_j = d_i[rng.permutation(300)[:250]].copy()
    flips = rng.random((250, 256)) < 0.08  # ~20 bits flipped per matching descriptor
    d_j = np.packbits(np.unpackbits(d_j, axis=1) ^ flips, axis=1)
    d_j = np.vstack([d_j, rng.integers(0, 256, (100, 32), dtype=np.uint8)])
    kp = lambda n: rng.uniform(0, 500, (n, 2)).astype(np.float32)  # noqa: E731
    pairs, ratios = match_ratios(Features(kp(300), d_i), Features(kp(350), d_j), 0.9, False, 80)
    D = np.unpackbits(d_i[:, None, :] ^ d_j[None, :, :], axis=2).sum(axis=2)
    order = np.argsort(D, axis=1, kind="stable")
    d1, d2 = D[np.arange(300), order[:, 0]], D[np.arange(300), order[:, 1]]
    ok = (d1 <= 80) & (d1 < 0.9 * d2)
    ref = {(q, order[q, 0]) for q in np.nonzero(ok)[0]}
    # one-to-one: a j claimed twice keeps its closest i
    best: dict[int, tuple[int, int]] = {}
    for q, t in sorted(ref):
        if t not in best or D[q, t] < best[t][1]:
            best[t] = (q, D[q, t])
    assert {(int(q), int(t)) for q, t in pairs} == {(q, t) for t, (q, _) in best.items()}
    assert len(pairs) > 200
    assert np.allclose(ratios, D[pairs[:, 0], pairs[:, 1]] / d2[pairs[:, 0]])


def _synthetic_correspondences(rng, n=150, sigma_px=0.5, f=480.0):
    from uavrel.lie import so3_exp
    R = so3_exp(np.array([0.03, 0.25, -0.02]))
    t = np.array([-0.9, 0.05, 0.2]); t /= np.linalg.norm(t)
    X = np.column_stack([rng.uniform(-30, 30, (n, 2)), rng.uniform(20, 80, n)])
    Xj = X @ R.T + t * 10.0
    x_i = X[:, :2] / X[:, 2:] + rng.normal(0, sigma_px / f, (n, 2))
    x_j = Xj[:, :2] / Xj[:, 2:] + rng.normal(0, sigma_px / f, (n, 2))
    return R, t, x_i, x_j


def test_refinement_and_fit_sigmas_are_calibrated() -> None:
    """Gauss-Newton on the Sampson error recovers (R, t); pose_sigmas predicts the spread of its errors."""
    from uavrel.vision.verify import _refine, pose_sigmas
    rng = np.random.default_rng(2)
    zr, zd = [], []
    for _ in range(40):
        R, t, x_i, x_j = _synthetic_correspondences(rng)
        Rh, th = _refine(R @ R_from_ypr(0.01, -0.01, 0.005), t + np.array([0.0, 0.03, -0.02]), x_i, x_j, 480.0)
        s_rot, s_dir = pose_sigmas(Rh, th, x_i, x_j, 480.0)
        zr.append(np.radians(geodesic_deg(Rh, R)) / (np.sqrt(3) * s_rot))
        zd.append(np.radians(angle_deg(th, t)) / (np.sqrt(2) * s_dir))
    assert 0.7 < np.sqrt(np.mean(np.square(zr))) < 1.4
    assert 0.7 < np.sqrt(np.mean(np.square(zd))) < 1.4


def test_triangulation_check_cheirality_and_points_at_infinity() -> None:
    from uavrel.vision.verify import _triangulate_check
    rng = np.random.default_rng(4)
    R, t, x_i, x_j = _synthetic_correspondences(rng, n=100, sigma_px=0.0)
    good, par = _triangulate_check(R, t, x_i, x_j, 2.0 / 480.0)
    assert good.all() and (par > 0).all()
    # the twisted pair (rotation by pi about the baseline) puts points behind a camera
    from uavrel.lie import so3_exp
    R_tw = so3_exp(np.pi * t) @ R
    assert _triangulate_check(R_tw, t, x_i, x_j, 2.0 / 480.0)[0].mean() < 0.1
    # very distant points: rays parallel within the noise still pass (in front of both cameras)
    far = np.column_stack([rng.uniform(-1, 1, (50, 2)) * 1e4, np.full(50, 1e5)])
    xi_f, xj_f = far[:, :2] / far[:, 2:], ((far @ R.T + t)[:, :2] / (far @ R.T + t)[:, 2:])
    xj_f = xj_f + rng.normal(0, 0.3 / 480.0, xj_f.shape)
    assert _triangulate_check(R, t, xi_f, xj_f, 2.0 / 480.0)[0].all()
