"""The solver on standard 3-D pose-graph benchmarks (g2o files: tests/g2o_data.py says where).

Published optima (SE-Sync, IJRR 2019, four significant digits) refer to the chordal
objective f = 2 F. tinyGrid3D and smallGrid3D have no published optimum: for them we check
that the given (odometry) start and the chordal start reach the same cost, and for
smallGrid3D the value measured independently in BASELINES.md section 7.2 (1.02540e3).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from g2o_data import g2o_path

from uavrel.graph.g2o import chordal_initial, g2o_problem, read_g2o, sesync_objective
from uavrel.graph.problem import compile_problem
from uavrel.graph.solver import LMParams, solve

PARAMS = LMParams(max_iterations=200, cost_rel_tol=1e-12)
#: Gauss-Newton converges only linearly on the chordal objective (large residuals); four printed
#: digits need far less than 1e-12 (SE-Sync itself stopped at a 1e-6 relative decrease).
PARAMS_LARGE = LMParams(max_iterations=400, cost_rel_tol=1e-8)


def _need(name: str) -> Path:
    return g2o_path(name)


def _solve(name: str, start: str, cost: str = "chordal", params: LMParams = PARAMS):
    g = read_g2o(_need(name))
    cp = compile_problem(g2o_problem(g, cost))
    init = g.poses if start == "given" else chordal_initial(g)
    res = solve(cp, init, params=params)
    assert res.converged, res.status
    states = {**res.states, min(g.poses): g.poses[min(g.poses)]}
    return g, res, states


def _matches_printed(f: float, printed: float) -> bool:
    """f rounds to the four significant digits the paper printed."""
    return float(f"{f:.3e}") == printed


def test_read_tiny_grid():
    g = read_g2o(_need("tinyGrid3D.g2o"))
    assert len(g.poses) == 9 and len(g.edges) == 11
    e = g.edges[0]
    np.testing.assert_allclose(np.diag(e.information), [100, 100, 100, 25, 25, 25])
    np.testing.assert_allclose(e.pose.R @ e.pose.R.T, np.eye(3), atol=1e-6)


def test_read_rejects_malformed_line(tmp_path):
    p = tmp_path / "bad.g2o"
    p.write_text("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nEDGE_SE3:QUAT 0 1 0.0 x\n")
    with pytest.raises(ValueError, match="bad.g2o:2"):
        read_g2o(p)


@pytest.mark.parametrize("cost", ["chordal", "geodesic"])
def test_tiny_grid_same_optimum_from_both_starts(cost):
    _, a, _ = _solve("tinyGrid3D.g2o", "given", cost)
    _, b, _ = _solve("tinyGrid3D.g2o", "chordal", cost)
    assert a.cost == pytest.approx(b.cost, rel=1e-9)
    assert a.cost < 0.2 * a.initial_cost


def test_small_grid_reaches_the_independent_value():
    g, a, st = _solve("smallGrid3D.g2o", "given")
    _, b, _ = _solve("smallGrid3D.g2o", "chordal")
    assert a.cost == pytest.approx(b.cost, rel=1e-8)
    assert 2 * a.cost == pytest.approx(1.02540e3, abs=0.01)
    assert sesync_objective(g, st) == pytest.approx(2 * a.cost, rel=1e-12)


@pytest.mark.slow
def test_parking_garage_reaches_published_optimum():
    """1661 poses, about 5 s: run with -m slow."""
    g, res, st = _solve("parking-garage.g2o", "given")
    assert _matches_printed(2 * res.cost, 1.263e0), 2 * res.cost
    assert sesync_objective(g, st) == pytest.approx(2 * res.cost, rel=1e-10)


@pytest.mark.slow
@pytest.mark.parametrize("name,f_star", [("sphere2500.g2o", 1.687e3), ("torus3D.g2o", 2.423e4),
                                         ("cubicle.g2o", 7.171e2)])
def test_large_benchmarks_reach_published_optimum(name, f_star):
    """From the chordal start; sphere about 20 s, cubicle 30 s, torus several minutes."""
    _, res, _ = _solve(name, "chordal", params=PARAMS_LARGE)
    assert _matches_printed(2 * res.cost, f_star), 2 * res.cost
