"""Robot-block Gauss--Seidel: the fast-forward (``StationaryMap``) ends in the explicit sweeps'
state, sweep count and charged packets, whether the run stops by its threshold or by its cap."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from g2o_data import g2o_path

from uavrel.baselines.dgs import DgsParams, run_dgs
from uavrel.baselines.linear_gs import BlockProblem, GsParams, StationaryMap, block_gauss_seidel
from uavrel.baselines.pgo import run_pgo
from uavrel.baselines.posegraph import contiguous_split, from_g2o
from uavrel.graph.g2o import read_g2o


def _chain(robots: int = 4, per: int = 5, isolated: bool = False, seed: int = 2) -> BlockProblem:
    """Robots in a chain, each with ``per`` columns: rows inside a robot and between neighbours,
    then one prior row on robot 0; with ``isolated``, one more robot whose rows touch only itself
    (it never has an updated neighbour, so flagged initialisation never lets it update)."""
    rng = np.random.default_rng(seed)
    n = robots + int(isolated)
    rows, ends = [], []
    for a in range(n):
        for _ in range(2 * per):
            r = np.zeros(n * per)
            r[a * per:(a + 1) * per] = rng.normal(size=per)
            rows.append(r); ends.append((a, a))
    for a in range(robots - 1):
        for _ in range(per):
            r = np.zeros(n * per)
            r[a * per:(a + 2) * per] = rng.normal(size=2 * per)
            rows.append(r); ends.append((a, a + 1))
    r = np.zeros(n * per); r[0] = 1.0
    rows.append(r); ends.append((0, 0))
    A = sp.csr_matrix(np.array(rows))
    B = rng.normal(size=(len(rows), 2))
    return BlockProblem(A, B, np.repeat(np.arange(n), per), np.array(ends), n)


def _both(P: BlockProblem, eta: float, cap: int, prior: frozenset[int] = frozenset({0})):
    x0 = np.zeros((P.A.shape[1], P.B.shape[1]))
    order = list(range(P.robots))
    slow = block_gauss_seidel(P, x0, order, GsParams(eta=eta, max_sweeps=cap), prior)
    fast = block_gauss_seidel(P, x0, order, GsParams(eta=eta, max_sweeps=cap, fast_forward=True), prior)
    return slow, fast


def test_fast_forward_stops_where_the_sweeps_stop():
    slow, fast = _both(_chain(), eta=1e-10, cap=100000)
    assert slow.converged and fast.converged
    assert fast.sweeps == slow.sweeps > 20
    assert any(r.repeat > 1 for r in fast.records)          # it did jump
    assert sum(r.repeat for r in fast.records) == fast.sweeps
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-10)


@pytest.mark.parametrize("cap", [7, 64, 1000])
def test_fast_forward_at_the_cap_is_the_capped_state(cap):
    """eta 0 never holds: both run to the cap and end in the same state."""
    slow, fast = _both(_chain(), eta=0.0, cap=cap)
    assert not slow.converged and not fast.converged
    assert slow.sweeps == fast.sweeps == cap
    assert sum(r.repeat for r in fast.records) == cap
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-10)


def test_a_robot_that_never_updates_keeps_both_from_stopping():
    slow, fast = _both(_chain(isolated=True), eta=1e-3, cap=300)
    assert not slow.converged and not fast.converged
    assert fast.sweeps == slow.sweeps == 300
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-10)


def test_the_map_is_one_sweep():
    """F x_S + g is what an explicit sweep gives from any state on the separators."""
    P = _chain()
    slow = block_gauss_seidel(P, np.zeros((P.A.shape[1], 2)), list(range(P.robots)),
                              GsParams(eta=0.0, max_sweeps=5), frozenset({0}))
    assert slow.records[-1].updated == list(range(P.robots))
    from uavrel.baselines.linear_gs import _RobotSystem
    systems = [_RobotSystem(P, a, frozenset({a - 1, a + 1} & set(range(P.robots)))) for a in range(P.robots)]
    m = StationaryMap(P, systems)
    x = np.random.default_rng(0).normal(size=(P.A.shape[1], 2))
    want = x.copy()
    for s in systems:
        want[s.cols] = s.solve(want)
    np.testing.assert_allclose(m.F @ x[m.S] + m.g, want[m.updated], atol=1e-12)
    # only the robots after robot 0 are read before they update: robot 0's columns are not in S
    assert not np.isin(m.S, systems[0].cols).any()


def test_dgs_on_small_grid_with_and_without_fast_forward():
    pg = from_g2o(read_g2o(g2o_path("smallGrid3D.g2o")))
    p = GsParams(eta=1e-9, max_sweeps=5000)
    q = GsParams(eta=1e-9, max_sweeps=5000, fast_forward=True)
    slow = run_pgo(pg, 5, "dgs", dgs=DgsParams(p, p, "information"))
    fast = run_pgo(pg, 5, "dgs", dgs=DgsParams(q, q, "information"))
    assert fast.detail["pose_sweeps"] == slow.detail["pose_sweeps"] == 5000
    assert fast.detail["rotation_sweeps"] == slow.detail["rotation_sweeps"]
    assert fast.packets_per_robot == slow.packets_per_robot
    assert fast.virtual_time_ms == pytest.approx(slow.virtual_time_ms, rel=1e-9)
    assert fast.cost == pytest.approx(slow.cost, rel=1e-12)
    r_slow = run_dgs(pg, contiguous_split(pg.n, 5), DgsParams(p, p, "unit"))
    r_fast = run_dgs(pg, contiguous_split(pg.n, 5), DgsParams(q, q, "unit"))
    assert r_fast.pose.sweeps == r_slow.pose.sweeps and r_fast.pose.converged
    np.testing.assert_allclose(r_fast.t, r_slow.t, atol=1e-9)
