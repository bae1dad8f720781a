"""DGS (BASELINES.md 1.7): exact rotations without noise, the distributed fixed point equals the
centralized two-stage estimate, GS beats Jacobi, and the smallGrid3D split lands near the optimum."""

from __future__ import annotations


import numpy as np
import pytest
from g2o_data import g2o_path

from uavrel.baselines.dgs import DgsParams, robot_order, colour_order, run_dgs, separator_counts, two_stage
from uavrel.baselines.linear_gs import GsParams
from uavrel.baselines.posegraph import PoseGraph, contiguous_split, from_g2o, sesync_cost
from uavrel.graph.g2o import read_g2o
from uavrel.lie import so3_exp

#: smallGrid3D's optimum, measured independently (BASELINES.md 7.2; not certified)
SMALL_GRID_F = 1.02540e3


def _pg(name: str) -> PoseGraph:
    p = g2o_path(name)
    return from_g2o(read_g2o(p))


def _noise_free(n: int = 12, seed: int = 3) -> tuple[PoseGraph, np.ndarray, np.ndarray]:
    """A ring with chords, measurements exact, pose 0 at the identity."""
    rng = np.random.default_rng(seed)
    R = so3_exp(rng.normal(size=(n, 3)))
    R[0] = np.eye(3)
    t = rng.normal(size=(n, 3)) * 3
    t[0] = 0
    pairs = [(k, (k + 1) % n) for k in range(n)] + [(k, (k + 4) % n) for k in range(0, n, 3)]
    i = np.array([a for a, _ in pairs]); j = np.array([b for _, b in pairs])
    Rm = R[i].transpose(0, 2, 1) @ R[j]
    tm = np.einsum("mba,mb->ma", R[i], t[j] - t[i])
    pg = PoseGraph(tuple(range(n)), i, j, Rm, tm, np.ones(len(i)), np.ones(len(i)), R, t)
    return pg, R, t


def test_noise_free_rotations_and_poses_are_exact():
    pg, R, t = _noise_free()
    res = run_dgs(pg, contiguous_split(pg.n, 4), DgsParams(GsParams(eta=1e-12, max_sweeps=3000),
                                                           GsParams(eta=1e-12, max_sweeps=3000)))
    np.testing.assert_allclose(res.R, R, atol=1e-8)
    np.testing.assert_allclose(res.t, t, atol=1e-7)
    assert sesync_cost(pg, res.R, res.t) < 1e-12


@pytest.mark.parametrize("weights", ["unit", "information"])
def test_fixed_point_equals_centralized_two_stage(weights):
    pg = _pg("tinyGrid3D.g2o")
    R2, t2 = two_stage(pg, weights)
    tight = GsParams(eta=1e-11, max_sweeps=20000)
    res = run_dgs(pg, contiguous_split(pg.n, 3), DgsParams(tight, tight, weights))
    assert res.rotation.converged and res.pose.converged
    assert sesync_cost(pg, res.R, res.t) == pytest.approx(sesync_cost(pg, R2, t2), rel=1e-6)
    np.testing.assert_allclose(res.t, t2, atol=1e-6)


def test_jacobi_is_slower_than_gauss_seidel():
    pg = _pg("smallGrid3D.g2o")
    s = contiguous_split(pg.n, 5)
    p = GsParams(eta=1e-3, max_sweeps=5000)
    gs = run_dgs(pg, s, DgsParams(p, p))
    pj = GsParams(eta=1e-3, max_sweeps=5000, update="jacobi")
    jac = run_dgs(pg, s, DgsParams(pj, pj))
    assert jac.rotation.sweeps + jac.pose.sweeps > gs.rotation.sweeps + gs.pose.sweeps


def test_order_starts_at_robot_zero_and_colours_are_proper():
    pg = _pg("smallGrid3D.g2o")
    s = contiguous_split(pg.n, 5)
    nb = s.neighbours(pg)
    order = robot_order(s, nb, separator_counts(pg, s))
    assert order[0] == 0 and sorted(order) == list(range(5))
    sweep, colour = colour_order(order, nb)
    assert sweep[0] == 0
    assert all(colour[a] != colour[b] for a in nb for b in nb[a])


def test_small_grid_split_is_near_the_optimum_with_information_weights():
    """Default thresholds (0.1): the two-stage estimate with the objective's own weights is within
    5 % of f*; with the reference code's unit weights it is not (23 % above), reported as such."""
    pg = _pg("smallGrid3D.g2o")
    res = run_dgs(pg, contiguous_split(pg.n, 5), DgsParams(weights="information"))
    assert sesync_cost(pg, res.R, res.t) < 1.05 * SMALL_GRID_F


def test_over_relaxed_variant_has_the_same_fixed_point_in_fewer_sweeps():
    """DSOR (relaxation 1.9, a labelled variant) converges to the same two-stage estimate as DGS,
    and on this split in fewer sweeps; relaxation 1 is DGS itself."""
    from uavrel.baselines.pgo import dgs_variant

    pg = _pg("tinyGrid3D.g2o")
    s = contiguous_split(pg.n, 3)
    R2, t2 = two_stage(pg, "unit")
    tight = GsParams(eta=1e-11, max_sweeps=20000)
    sor = GsParams(eta=1e-11, max_sweeps=20000, gamma=1.9)
    gs = run_dgs(pg, s, DgsParams(tight, tight))
    dsor = run_dgs(pg, s, DgsParams(sor, sor))
    assert dsor.rotation.converged and dsor.pose.converged
    np.testing.assert_allclose(dsor.t, t2, atol=1e-6)
    assert dsor.rotation.sweeps + dsor.pose.sweeps < gs.rotation.sweeps + gs.pose.sweeps
    assert dgs_variant(DgsParams(tight, tight)) == "dgs" and dgs_variant(DgsParams(sor, sor)) == "dsor"
