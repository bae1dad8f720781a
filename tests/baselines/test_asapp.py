"""ASAPP: gradient formulas, repeatability from the seed, convergence on a smallGrid3D split,
and survival of packet loss."""

from __future__ import annotations


import numpy as np
import pytest
from g2o_data import g2o_path

from uavrel.baselines.asapp import (AsappParams, _Robot, apply_gradient_operator, dpgo_cost, gradient_operator,
                                    lifting_matrix, polar, round_poses, run_asapp)
from uavrel.baselines.dgs import DgsParams, run_dgs
from uavrel.baselines.linear_gs import GsParams
from uavrel.baselines.posegraph import contiguous_split, from_g2o, sesync_cost
from uavrel.graph.g2o import read_g2o
from uavrel.lie import so3_exp

SMALL_GRID_F = 1.02540e3


def _pg(name: str):
    p = g2o_path(name)
    return from_g2o(read_g2o(p))


def test_gradient_matches_finite_differences():
    pg = _pg("tinyGrid3D.g2o")
    s = contiguous_split(pg.n, 3)
    rng = np.random.default_rng(1)
    Y = pg.R0 @ so3_exp(0.1 * rng.normal(size=(pg.n, 3)))
    p = pg.t0 + 0.1 * rng.normal(size=(pg.n, 3))
    r = _Robot(pg, s, 1, Y, p)
    gY, gp = r.gradient()
    h = 1e-6
    for k, (a, b) in enumerate([(0, 0), (1, 2), (2, 1)]):
        pose = r.own[k]
        Yp = Y.copy(); Yp[pose, a, b] += h
        Ym = Y.copy(); Ym[pose, a, b] -= h
        fd = (dpgo_cost(pg, Yp, p) - dpgo_cost(pg, Ym, p)) / (2 * h)
        assert gY[k, a, b] == pytest.approx(fd, rel=1e-5, abs=1e-6)
        pp = p.copy(); pp[pose, a] += h
        pm = p.copy(); pm[pose, a] -= h
        assert gp[k, a] == pytest.approx((dpgo_cost(pg, Y, pp) - dpgo_cost(pg, Y, pm)) / (2 * h), rel=1e-5, abs=1e-6)


def test_rounding_undoes_a_global_reflection():
    rng = np.random.default_rng(0)
    R = so3_exp(rng.normal(size=(5, 3))); t = rng.normal(size=(5, 3))
    F = np.diag([1.0, 1.0, -1.0])
    R2, t2 = round_poses(F @ R, t @ F)
    np.testing.assert_allclose(R2, R, atol=1e-12)
    np.testing.assert_allclose(t2, t, atol=1e-12)


def _start(pg, k):
    s = contiguous_split(pg.n, k)
    d = run_dgs(pg, s, DgsParams(GsParams(max_sweeps=50), GsParams(max_sweeps=50)))
    return s, d


def test_same_seed_same_run_and_another_seed_differs():
    pg = _pg("tinyGrid3D.g2o")
    s, d = _start(pg, 3)
    a = run_asapp(pg, s, d.R, d.t, AsappParams(duration_s=0.05, seed=4))
    b = run_asapp(pg, s, d.R, d.t, AsappParams(duration_s=0.05, seed=4))
    c = run_asapp(pg, s, d.R, d.t, AsappParams(duration_s=0.05, seed=5))
    assert a.updates == b.updates and np.array_equal(a.t, b.t)
    assert a.updates != c.updates


def test_the_duration_bounds_a_run_unless_an_update_cap_is_set():
    pg = _pg("tinyGrid3D.g2o")
    s, d = _start(pg, 3)
    free = run_asapp(pg, s, d.R, d.t, AsappParams(duration_s=0.2))
    assert free.stop == "duration" and sum(free.updates) > 500      # 3 robots at 1000 Hz
    capped = run_asapp(pg, s, d.R, d.t, AsappParams(duration_s=0.2, max_updates=50))
    assert capped.stop == "max_updates" and sum(capped.updates) == 50 and capped.virtual_time_s < 0.05


def test_small_grid_split_reaches_the_optimum():
    """Paper step and rate (5e-4, 1000 Hz), 1.5 s of virtual time: within 1 % of f*."""
    pg = _pg("smallGrid3D.g2o")
    s, d = _start(pg, 5)
    r = run_asapp(pg, s, d.R, d.t, AsappParams(duration_s=1.5), samples=0)
    assert sesync_cost(pg, r.R, r.t) < 1.01 * SMALL_GRID_F
    assert r.stop == "duration" and min(r.updates) > 1000


def test_survives_ten_percent_loss():
    pg = _pg("smallGrid3D.g2o")
    s, d = _start(pg, 5)
    r = run_asapp(pg, s, d.R, d.t, AsappParams(duration_s=1.5, loss=0.1), samples=0)
    assert 0.07 * sum(r.sent) < r.lost < 0.13 * sum(r.sent)
    assert sesync_cost(pg, r.R, r.t) < 1.01 * SMALL_GRID_F


def test_rank_five_rounding_recovers_lifted_poses_up_to_the_gauge():
    """Lifting by dpgo's matrix and rounding (BASELINES.md 2.5) give back the poses up to one global
    rotation: same SE-Sync cost, same relative rotations."""
    pg = _pg("tinyGrid3D.g2o")
    L = lifting_matrix(5, seed=3)
    np.testing.assert_allclose(L.T @ L, np.eye(3), atol=1e-12)
    R, t = round_poses(np.einsum("ra,nab->nrb", L, pg.R0), pg.t0 @ L.T)
    G = R[0] @ pg.R0[0].T
    np.testing.assert_allclose(R, G @ pg.R0, atol=1e-9)
    np.testing.assert_allclose(t, pg.t0 @ G.T, atol=1e-9)
    assert sesync_cost(pg, R, t) == pytest.approx(sesync_cost(pg, pg.R0, pg.t0), rel=1e-9)


def test_monitor_stops_at_the_first_scoring_within_the_target():
    pg = _pg("smallGrid3D.g2o")
    s, d = _start(pg, 5)
    target = 1.01 * SMALL_GRID_F
    r = run_asapp(pg, s, d.R, d.t, AsappParams(duration_s=3.0, target_cost=target, check_s=0.05), samples=0)
    assert r.stop == "target" and r.virtual_time_s < 3.0
    costs = [c[1] for c in r.checks]
    assert costs[-1] <= target and all(c > target for c in costs[:-1])
    assert r.virtual_time_s == pytest.approx(r.checks[-1][0])


def test_position_preconditioner_is_the_own_block_of_the_gradient_map():
    """(L_aa + 0.1 I) z = L_aa delta for z = pre.solve(L_aa delta), L_aa read off the gradient:
    the position gradient is linear in the own positions with the neighbours' copies fixed."""
    pg = _pg("smallGrid3D.g2o")
    s = contiguous_split(pg.n, 4)
    r = _Robot(pg, s, 2, pg.R0, pg.t0)
    r.factor_preconditioner()
    g0 = r.gradient()[1]
    delta = np.random.default_rng(2).normal(size=(r.no, 3))
    r.p[: r.no] += delta
    Ld = r.gradient()[1] - g0
    z = r.pre.solve(Ld)
    r.p[: r.no] += z - delta
    Lz = r.gradient()[1] - g0
    np.testing.assert_allclose(Lz + 0.1 * z, Ld, atol=1e-8 * np.abs(Ld).max())


def test_polar_factor_is_the_svd_factor_near_and_far_from_the_manifold():
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.standard_normal((40, 5, 3)))
    near = Q + 1e-3 * rng.standard_normal(Q.shape)           # a gradient step's size: the iterations
    far = rng.standard_normal((40, 5, 3))                     # beyond POLAR_NEAR: the eigendecomposition
    for X in (near, far, np.concatenate([near, far])):
        U, _, Vt = np.linalg.svd(X, full_matrices=False)
        P = polar(X)
        assert np.abs(P - U @ Vt).max() < 1e-13
        assert np.abs(P.transpose(0, 2, 1) @ P - np.eye(3)).max() < 1e-14


def test_gradient_operator_equals_the_per_edge_terms():
    pg = _pg("smallGrid3D.g2o")
    rng = np.random.default_rng(4)
    Y = rng.standard_normal((pg.n, 5, 3)); p = rng.standard_normal((pg.n, 5))
    G = gradient_operator(pg.i, pg.j, pg.n, pg.n, pg.kappa, pg.tau, pg.R, pg.t)
    gY, gp = apply_gradient_operator(G, Y, p)
    # the per-edge terms of dpgo's cost, summed onto the poses
    ER = Y[pg.j] - Y[pg.i] @ pg.R
    et = p[pg.j] - p[pg.i] - np.einsum("mab,mb->ma", Y[pg.i], pg.t)
    kE, te = pg.kappa[:, None, None] * ER, pg.tau[:, None] * et
    hY, hp = np.zeros_like(Y), np.zeros_like(p)
    np.add.at(hY, pg.i, -(kE @ pg.R.transpose(0, 2, 1)) - te[:, :, None] * pg.t[:, None, :])
    np.add.at(hY, pg.j, kE)
    np.add.at(hp, pg.i, -te)
    np.add.at(hp, pg.j, te)
    assert np.abs(gY - hY).max() < 1e-9 * np.abs(hY).max()
    assert np.abs(gp - hp).max() < 1e-9 * np.abs(hp).max()
