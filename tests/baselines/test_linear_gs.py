"""Robot-block Gauss--Seidel: the fast-forward (``StationaryMap``) ends in the explicit sweeps'
state, sweep count and charged packets, whether the run stops by its threshold or by its cap."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from g2o_data import g2o_path

from uavrel.baselines.dgs import DgsParams, run_dgs
from uavrel.baselines.linear_gs import RIDGE, BlockProblem, GsParams, StationaryMap, block_gauss_seidel
from uavrel.baselines.pgo import run_pgo
from uavrel.baselines.posegraph import contiguous_split, from_g2o
from uavrel.graph.g2o import read_g2o


def _chain(robots: int = 4, per: int = 5, isolated: bool = False, seed: int = 2) -> BlockProblem:
    """Robots in a chain, each with ``per`` columns: weak rows inside a robot and strong ones
    between neighbours (so Gauss--Seidel converges slowly: eta 1e-10 after about 5600 sweeps),
    then one prior row on robot 0; with ``isolated``, one more robot whose rows touch only itself
    (it never has an updated neighbour, so flagged initialisation never lets it update)."""
    rng = np.random.default_rng(seed)
    n = robots + int(isolated)
    rows, ends = [], []
    for a in range(n):
        for _ in range(2 * per):
            r = np.zeros(n * per)
            r[a * per:(a + 1) * per] = 0.05 * rng.normal(size=per)     # weak: a slow sweep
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


@pytest.mark.parametrize("cap", [7, 64, 1000, 4097])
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
    """A sweep leaves x* as it is and takes any state to x* + F (x_S - x*_S)."""
    P = _chain()
    m = StationaryMap.every_row(P, range(P.robots))
    systems = m.systems
    x = np.random.default_rng(0).normal(size=(P.A.shape[1], 2))
    star = m.fixed_point(x)

    def sweep(v: np.ndarray) -> np.ndarray:
        v = v.copy()
        for sy in systems:
            v[sy.cols] = sy.solve(v)
        return v

    at_star = x.copy()
    at_star[m.updated] = star
    np.testing.assert_allclose(sweep(at_star)[m.updated], star, atol=1e-9)
    np.testing.assert_allclose(sweep(x)[m.updated], star + m.F @ (x[m.S] - star[m.rows_S]), atol=1e-9)
    # only what robots after the first read before they update carries over: not robot 0's columns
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


def test_a_block_that_does_not_factor_gets_the_ridge_and_the_others_do_not():
    P = _chain()
    A = P.A.tolil()
    A[:, 7] = 0.0                                    # robot 1's third column: no row reaches it
    P = BlockProblem(A.tocsr(), P.B, P.col_owner, P.row_ends, P.robots)
    systems = StationaryMap.every_row(P, range(P.robots)).systems
    assert [float(sy.N.diagonal().min()) for sy in systems][1] == pytest.approx(RIDGE)
    assert min(float(abs(systems[a].N.diagonal()).min()) for a in (0, 2, 3)) > 1e-3
    slow, fast = _both(P, eta=1e-10, cap=100000)
    assert fast.sweeps == slow.sweeps and fast.converged
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-9)


def test_a_threshold_under_the_rounding_of_a_sweep_takes_the_fast_forward_to_the_cap():
    """The exact change falls without end, the explicit sweeps' change only to the rounding of a
    sweep. Under it (eta 1e-40) the explicit sweeps stop only if they hit a bitwise fixed point
    (change exactly 0), which the fast-forward cannot foresee: it goes to the cap and says why,
    in the same state to rounding."""
    slow, fast = _both(_chain(), eta=1e-40, cap=40000)
    assert slow.converged and all(c == 0.0 for c in slow.records[-1].change.values())
    assert not fast.converged and fast.at_floor and fast.sweeps == 40000
    assert sum(r.repeat for r in fast.records) == 40000
    assert [r.repeat > 1 for r in fast.records].count(True) == 2        # the jump, then to the cap
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-10)
    above = _both(_chain(), eta=1e-10, cap=40000)[1]
    assert above.converged and not above.at_floor


def test_no_robot_that_may_start_leaves_both_at_x0():
    """Flagged initialisation without a prior robot: nobody ever updates, fast-forward or not."""
    P = _chain()
    slow, fast = _both(P, eta=1e-6, cap=50, prior=frozenset())
    assert slow.sweeps == fast.sweeps == 50 and not fast.converged
    assert not fast.x.any() and not slow.x.any()
