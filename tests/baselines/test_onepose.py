"""One-pose-per-UAV DGS and ASAPP updates on mixed measurements (uavrel/baselines/onepose.py)."""

from __future__ import annotations

import numpy as np
import pytest

from uavrel.baselines import onepose
from uavrel.baselines.onepose import BearingEdge, Edges, PoseEdge, RangeEdge
from uavrel.lie import so3_exp

rng = np.random.default_rng(7)
N = 4
R = so3_exp(0.4 * rng.normal(size=(N, 3)))
T = rng.normal(size=(N, 3)) * 20
PAIRS = [(0, 1), (1, 2), (2, 3), (0, 2)]


def _edges() -> Edges:
    pose = tuple(PoseEdge(a, b, R[a].T @ R[b], R[a].T @ (T[b] - T[a]), 50.0, 2.0) for a, b in PAIRS)
    bear = tuple(BearingEdge(a, b, R[a].T @ (T[b] - T[a]) / np.linalg.norm(T[b] - T[a]), 3.0)
                 for a, b in [(1, 0), (3, 1), (1, 3)])
    rngs = tuple(RangeEdge(a, b, float(np.linalg.norm(T[b] - T[a])), 100.0) for a, b in [(0, 1), (1, 3)])
    return Edges(pose, bear, rngs)


def test_rotation_update_is_exact_at_the_truth():
    M = {j: R[j] for j in range(N) if j != 1}
    np.testing.assert_allclose(onepose.dgs_rotation(1, _edges(), M), R[1], atol=1e-12)
    assert onepose.dgs_rotation(1, _edges(), {}) is None


@pytest.mark.parametrize("unit", [True, False])
def test_pose_update_is_exact_at_the_truth(unit):
    Rhat = {j: R[j] for j in range(N)}
    delta = {j: np.r_[np.zeros(3), T[j]] for j in range(N) if j != 1}
    t_lin = {j: T[j] + 0.5 for j in range(N)}       # ranges linearised elsewhere: still exact at the truth
    new = onepose.dgs_pose(1, _edges(), Rhat, delta, t_lin, np.zeros(6), unit)
    np.testing.assert_allclose(new[:3], 0.0, atol=1e-7)
    np.testing.assert_allclose(new[3:], T[1], atol=1e-6)


def _cost(me_vars, X, s_of, edges) -> float:
    """1/2-convention cost of every edge (for finite differences)."""
    f = 0.0
    for e in edges.pose:
        (Ya, pa), (Yb, pb) = X[e.a], X[e.b]
        f += 0.5 * (e.kappa * np.sum((Yb - Ya @ e.R) ** 2) + e.tau * np.sum((pb - pa - Ya @ e.t) ** 2))
    for e in edges.bearing:
        (Ya, pa), (_, pb) = X[e.a], X[e.b]
        f += 0.5 * e.w * np.sum((pb - pa - s_of[(e.a, e.b)] * Ya @ e.u) ** 2)
    for e in edges.range:
        f += 0.5 * e.w * (np.linalg.norm(X[e.b][1] - X[e.a][1]) - e.d) ** 2
    return f


def test_asapp_gradient_is_zero_at_the_truth_and_matches_finite_differences():
    ed = _edges()
    X = {j: (R[j].copy(), T[j].copy()) for j in range(N)}
    s_of = {(e.a, e.b): float(np.linalg.norm(T[e.b] - T[e.a])) for e in ed.bearing}
    gY, gp, gs = onepose.asapp_gradient(1, ed, X, s_of)
    assert np.abs(gY).max() < 1e-8 and np.abs(gp).max() < 1e-8 and max(abs(v) for v in gs.values()) < 1e-8
    X = {j: (R[j] @ so3_exp(0.05 * rng.normal(size=3)), T[j] + rng.normal(size=3)) for j in range(N)}
    s_of = {k: v * 1.1 for k, v in s_of.items()}
    gY, gp, gs = onepose.asapp_gradient(1, ed, X, s_of)
    h = 1e-6
    for a, b in [(0, 0), (2, 1)]:
        Xp = dict(X); Y = X[1][0].copy(); Y[a, b] += h; Xp[1] = (Y, X[1][1])
        Xm = dict(X); Y = X[1][0].copy(); Y[a, b] -= h; Xm[1] = (Y, X[1][1])
        assert gY[a, b] == pytest.approx((_cost(None, Xp, s_of, ed) - _cost(None, Xm, s_of, ed)) / (2 * h), rel=1e-5)
    for a in range(3):
        Xp = dict(X); Xp[1] = (X[1][0], X[1][1] + h * np.eye(3)[a])
        Xm = dict(X); Xm[1] = (X[1][0], X[1][1] - h * np.eye(3)[a])
        assert gp[a] == pytest.approx((_cost(None, Xp, s_of, ed) - _cost(None, Xm, s_of, ed)) / (2 * h), rel=1e-5)
    for j in gs:
        sp = dict(s_of); sp[(1, j)] += h
        sm = dict(s_of); sm[(1, j)] -= h
        assert gs[j] == pytest.approx((_cost(None, X, sp, ed) - _cost(None, X, sm, ed)) / (2 * h), rel=1e-5)


def test_asapp_step_stays_on_O3_and_lowers_the_cost():
    ed = _edges()
    X = {j: (R[j] @ so3_exp(0.05 * rng.normal(size=3)), T[j] + rng.normal(size=3)) for j in range(N)}
    s_of = {(e.a, e.b): float(np.linalg.norm(T[e.b] - T[e.a])) for e in ed.bearing}
    v = onepose.AsappVars(X[1][0].copy(), X[1][1].copy(), {b: s for (a, b), s in s_of.items() if a == 1})
    before = _cost(None, X, s_of, ed)
    gamma = 1.0 / onepose.asapp_lipschitz(1, ed)
    for _ in range(20):
        X[1] = (v.Y, v.p)
        s = {**s_of, **{(1, j): x for j, x in v.s.items()}}
        onepose.asapp_step(v, *onepose.asapp_gradient(1, ed, X, s), gamma)
    X[1] = (v.Y, v.p)
    assert _cost(None, X, {**s_of, **{(1, j): x for j, x in v.s.items()}}, ed) < before
    np.testing.assert_allclose(v.Y.T @ v.Y, np.eye(3), atol=1e-12)
