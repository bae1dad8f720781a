"""uavrel.formation.sdp_ipm: the structured interior-point solver solves the SDP baseline's program.

The reference is the same program through cvxpy and Clarabel (``SdpConfig(solver="CLARABEL")``).
Both stop at a small relative gap, so their objectives must agree to about that (allowed 1e-6); on
a nearly complete graph the optimum is well determined, so their read-outs must agree as well.
"""

from __future__ import annotations

import numpy as np
import pytest

from uavrel.formation.rangegraph import RangeGraph, measure_ranges
from uavrel.formation.sdp import SdpConfig, _cvxpy_solve, sdp
from uavrel.formation.sdp_ipm import _complement_basis, solve_l1reg

LAM = SdpConfig().lam


def _objective(G: np.ndarray, g: RangeGraph, d2: np.ndarray) -> float:
    i, j = g.edges[:, 0], g.edges[:, 1]
    q = G[i, i] + G[j, j] - 2 * G[i, j]
    return float(np.abs(q - d2).sum() - LAM / g.n * np.trace(G))


def _graph(n: int, R: float, sigma: float, seed: int) -> RangeGraph:
    rng = np.random.default_rng(seed)
    X = rng.uniform(0.0, 100.0, (n, 3))
    g = measure_ranges(X, R, sigma, rng)
    return g.induced(g.largest_component())


def _dists(X: np.ndarray) -> np.ndarray:
    return np.linalg.norm(X[:, None] - X[None], axis=2)


def test_complement_basis_is_orthonormal_and_orthogonal_to_ones():
    V = _complement_basis(7)
    assert V.shape == (7, 6)
    assert np.allclose(V.T @ V, np.eye(6), atol=1e-14)
    assert np.allclose(V.T @ np.ones(7), 0.0, atol=1e-14)


@pytest.mark.parametrize("n,R,sigma,seed", [(30, 200.0, 1.0, 1), (40, 60.0, 1.0, 2), (25, 45.0, 5.0, 3)])
def test_same_optimum_as_clarabel(n, R, sigma, seed):
    g = _graph(n, R, sigma, seed)
    scale = float(np.median(g.d_m))
    d2 = (g.d_m / scale) ** 2
    res = solve_l1reg(g.n, g.edges, d2, LAM / g.n)
    assert res is not None and res.accurate
    status, G_ref = _cvxpy_solve(g.n, g, d2, SdpConfig(), "CLARABEL")
    assert status == "optimal"
    f, f_ref = _objective(res.G, g, d2), _objective(G_ref, g, d2)
    assert abs(f - f_ref) <= 1e-6 * abs(f_ref)
    assert abs(res.primal_objective - f) <= 1e-6 * abs(f_ref)      # the reported objective is G's
    assert np.abs(res.G.sum(axis=1)).max() < 1e-9 * np.trace(res.G)    # centred by construction
    assert np.linalg.eigvalsh(res.G)[0] > -1e-9 * np.trace(res.G)      # PSD


def test_dense_graph_read_out_matches_clarabel():
    g = _graph(30, 200.0, 1.0, 4)                       # every pair in range: a well-determined optimum
    assert g.m == 30 * 29 // 2
    ours, ref = sdp(g), sdp(g, SdpConfig(solver="CLARABEL"))
    assert ours.status == "optimal" and ref.status == "optimal"
    assert np.abs(_dists(ours.positions) - _dists(ref.positions)).max() < 5e-3


def test_exact_ranges_recover_the_configuration():
    rng = np.random.default_rng(5)
    X = rng.uniform(0.0, 50.0, (20, 3))
    g = measure_ranges(X, 1e3, 0.0, rng)                # all pairs, no noise: the lift is exact
    res = sdp(g)
    # a zero-residual optimum is degenerate for both solvers (Clarabel too reports it inaccurate);
    # whichever answers, the configuration comes back
    assert res.status in ("optimal", "optimal_inaccurate")
    assert np.abs(_dists(res.positions) - _dists(X)).max() < 1e-2


def test_unbounded_program_is_not_solved_and_sdp_falls_back():
    g = _graph(20, 60.0, 1.0, 6)
    scale = float(np.median(g.d_m))
    # a spread weight above the graph's algebraic connectivity makes the dual infeasible: pulling
    # the nodes apart gains more trace than it costs in L1 residual, without bound
    L = np.zeros((g.n, g.n))
    np.add.at(L, (g.edges[:, 0], g.edges[:, 1]), -1.0)
    L = L + L.T
    L[np.diag_indices(g.n)] = -L.sum(axis=1)
    lam = 2.0 * np.linalg.eigvalsh(L)[1] * g.n
    assert solve_l1reg(g.n, g.edges, (g.d_m / scale) ** 2, lam / g.n) is None
    res = sdp(g, SdpConfig(lam=lam))                   # Clarabel's verdict, then the MDS fallback
    assert res.status not in ("optimal", "optimal_inaccurate") and res.positions.shape == (g.n, 3)
