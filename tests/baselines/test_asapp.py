"""ASAPP: gradient formulas, repeatability from the seed, convergence on a smallGrid3D split,
and survival of packet loss."""

from __future__ import annotations


import numpy as np
import pytest
from g2o_data import g2o_path

from uavrel.baselines.asapp import AsappParams, _Robot, dpgo_cost, round_poses, run_asapp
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
