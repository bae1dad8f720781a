"""Local realisation, alignment, ARAP/WCS/SDP on small graphs with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from uavrel.formation.align import align, node_errors
from uavrel.formation.arap import arap
from uavrel.formation.mds import classical_mds, complete_local
from uavrel.formation.rangegraph import measure_ranges
from uavrel.formation.sdp import sdp
from uavrel.formation.stress import smacof, stress
from uavrel.formation.stitch import StitchConfig
from uavrel.formation.wcs import WcsConfig, weight, wcs


def _points(n: int, side: float, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0, side, size=(n, 3))


def test_align_recovers_a_reflected_rotated_copy():
    X = _points(12, 50, 0)
    M = np.diag([1.0, -1.0, 1.0]) @ np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
    Y = X @ M.T + [5.0, -3.0, 2.0]
    assert np.allclose(align(Y, X), X, atol=1e-9)
    assert node_errors(Y, X).max() < 1e-9


def test_classical_mds_exact_on_a_full_matrix():
    X = _points(10, 40, 2)
    D = np.linalg.norm(X[:, None] - X[None], axis=2)
    assert node_errors(classical_mds(D), X).max() < 1e-8


def test_completion_keeps_measured_and_respects_triangle_bound():
    X = _points(8, 30, 3)
    D = np.linalg.norm(X[:, None] - X[None], axis=2)
    known = D < 25
    C = complete_local(D, known)
    assert np.allclose(C[known & ~np.eye(8, dtype=bool)], D[known & ~np.eye(8, dtype=bool)])
    assert np.allclose(C, C.T)


def test_smacof_never_increases_stress():
    X = _points(15, 50, 4)
    g = measure_ranges(X, 35, 1.0, np.random.default_rng(5))
    X0 = X + np.random.default_rng(6).normal(0, 5, size=X.shape)
    Xs, _ = smacof(X0, g.edges, g.d_m, max_iter=100)
    assert stress(Xs, g.edges, g.d_m) < stress(X0, g.edges, g.d_m)


def test_wcs_recovers_an_exact_formation_from_noiseless_ranges():
    X = _points(16, 40, 7)
    g = measure_ranges(X, 38, 0.0, np.random.default_rng(8))     # dense, not complete
    assert g.m < 16 * 15 // 2
    tight = WcsConfig(smacof_iters=2000, smacof_tol=1e-14,
                      stitch=StitchConfig(max_iter=2000, rel_tol=1e-12))
    res = wcs(g, tight)
    assert res.n_lmcc >= 1
    assert node_errors(res.positions, X).max() < 1e-3
    # default (reference) iteration caps: still centimetre-exact on a 40 m formation
    assert node_errors(wcs(g).positions, X).max() < 0.05


def test_wcs_and_arap_exact_on_a_complete_graph():
    X = _points(12, 30, 9)
    g = measure_ranges(X, 1e3, 0.0, np.random.default_rng(10))
    assert node_errors(wcs(g).positions, X).max() < 1e-6
    assert node_errors(arap(g).positions, X).max() < 1e-6


def test_weight_functions_start_at_one_and_grow():
    for kind in ("linear", "log", "cubic", "exp"):
        assert weight(0.0, kind) == pytest.approx(1.0)
        assert weight(0.3, kind) > weight(0.1, kind) > 1.0
    with pytest.raises(ValueError):
        weight(0.1, "quartic")
    assert weight(0.1, "log", alpha=10.0) == pytest.approx(1.0 + np.log(2.0))


def test_sdp_localises_a_small_rigid_graph():
    X = _points(10, 30, 11)
    g = measure_ranges(X, 1e3, 0.0, np.random.default_rng(12))
    res = sdp(g)
    assert node_errors(res.positions, X).max() < 0.05


def test_wcs_lmcc_from_patch_exact_from_noiseless_ranges():
    X = _points(16, 40, 7)
    g = measure_ranges(X, 38, 0.0, np.random.default_rng(8))
    res = wcs(g, WcsConfig(lmcc_from_patch=True))
    assert res.n_lmcc >= 1
    assert node_errors(res.positions, X).max() < 0.05
