"""LM solver: same optimum as scipy, assembly, gauge and fixed handling, priors, robust loss, errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from uavrel.graph.measurements import MeasurementSet, PosePrior, Range
from uavrel.graph.problem import Problem, compile_problem
from uavrel.graph.solver import LMParams, evaluate_cost, information_matrix, jacobian, residuals, solve
from uavrel.lie import Pose, so3_exp, so3_log

from .synth import CAMERA, perturb, scene

TIGHT = LMParams(max_iterations=200, cost_rel_tol=1e-14, step_tol=1e-12, gradient_tol=1e-12)


def _retracted(base: dict[int, Pose], ids, x: np.ndarray) -> dict[int, Pose]:
    out = dict(base)
    for k, i in enumerate(ids):
        d = x[6 * k: 6 * k + 6]
        out[i] = Pose(base[i].R @ so3_exp(d[:3]), base[i].t + d[3:])
    return out


def _scipy_solve(cp, init, priors=()):
    """scipy's trust-region least squares with its own 3-point finite-difference Jacobian,
    on our residual function, parametrised by the same retraction around ``init``."""
    ids = cp.problem.free
    fun = lambda x: residuals(cp, _retracted(init, ids, x), priors)  # noqa: E731
    sol = least_squares(fun, np.zeros(6 * len(ids)), method="trf", jac="3-point", xtol=1e-15, ftol=1e-15,
                        gtol=1e-15, max_nfev=20000)
    return sol.cost, _retracted(init, ids, sol.x)


def _assert_states_close(a: dict[int, Pose], b: dict[int, Pose], ids, tol):
    for i in ids:
        np.testing.assert_allclose(a[i].t, b[i].t, atol=tol)
        assert np.linalg.norm(so3_log(a[i].R.T @ b[i].R)) < tol


def _assert_observable(cp, states, priors=()):
    """The optimum is unique (no gauge or unobserved direction), so states can be compared."""
    assert np.linalg.eigvalsh(information_matrix(cp, states, priors))[0] > 1e-6


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_scipy_least_squares_rooted(seed):
    truth, ms = scene(seed, n=6, cv_chain=True)
    free = tuple(range(2, 7))
    cp = compile_problem(Problem(free, frozenset({1}), ms, CAMERA))
    init = perturb(np.random.default_rng(100 + seed), truth, free, 0.05, 0.5)
    res = solve(cp, init, params=TIGHT)
    assert res.converged, res.status
    _assert_observable(cp, {**res.states, 1: truth[1]})
    assert res.cost < res.initial_cost
    assert set(res.states) == set(free)
    c_sp, st_sp = _scipy_solve(cp, init)
    assert abs(res.cost - c_sp) <= 1e-8 * c_sp
    _assert_states_close(res.states, st_sp, free, 1e-6)


def test_matches_scipy_with_priors_and_no_fixed_pose():
    """PBM-style gauge: nothing fixed, priors on the neighbours."""
    truth, ms = scene(5, n=6, cv_chain=True)
    free = tuple(range(1, 7))
    rng = np.random.default_rng(9)
    pri = perturb(rng, truth, range(2, 7), 0.02, 0.2)
    priors = [PosePrior(i, pri[i], np.radians(10.0), 1.0) for i in range(2, 7)]
    cp = compile_problem(Problem(free, frozenset(), ms, CAMERA, prior_ids=tuple(range(2, 7))))
    init = perturb(rng, truth, free, 0.05, 0.5)
    res = solve(cp, init, priors, TIGHT)
    assert res.converged, res.status
    _assert_observable(cp, res.states, priors)
    c_sp, st_sp = _scipy_solve(cp, init, priors)
    assert abs(res.cost - c_sp) <= 1e-8 * c_sp
    _assert_states_close(res.states, st_sp, free, 1e-6)


def test_dense_and_sparse_paths_agree():
    truth, ms = scene(3, n=7, cv_chain=True)
    p = Problem(tuple(range(2, 8)), frozenset({1}), ms, CAMERA)
    init = perturb(np.random.default_rng(1), truth, p.free, 0.05, 0.5)
    a = solve(compile_problem(p), init, params=TIGHT)
    cps = compile_problem(p, dense_max_dof=0)
    assert not cps.dense
    b = solve(cps, init, params=TIGHT)
    assert abs(a.cost - b.cost) <= 1e-10 * a.cost
    _assert_states_close(a.states, b.states, p.free, 1e-8)
    np.testing.assert_allclose(information_matrix(cps, init), information_matrix(compile_problem(p), init),
                               rtol=1e-12, atol=1e-9)


def test_jacobian_matches_finite_differences_of_residuals_and_assembly():
    truth, ms = scene(4, n=6)
    free = (2, 4, 5, 6)                     # 1 and 3 fixed: edges with fixed ends must drop their columns
    rng = np.random.default_rng(2)
    pri = perturb(rng, truth, free, 0.02, 0.2)
    priors = [PosePrior(i, pri[i], np.radians(5.0), 0.5) for i in (4, 6)]
    cp = compile_problem(Problem(free, frozenset({1, 3}), ms, CAMERA, prior_ids=(6, 4)))
    x0 = perturb(rng, truth, free, 0.05, 0.5)
    J = jacobian(cp, x0, priors).toarray()
    r0 = residuals(cp, x0, priors)
    assert J.shape == (len(r0), 6 * len(free))
    h = 1e-6
    Jfd = np.zeros_like(J)
    for c in range(J.shape[1]):
        e = np.zeros(J.shape[1]); e[c] = h
        Jfd[:, c] = (residuals(cp, _retracted(x0, free, e), priors)
                     - residuals(cp, _retracted(x0, free, -e), priors)) / (2 * h)
    np.testing.assert_allclose(J, Jfd, atol=1e-5 * np.abs(Jfd).max())
    np.testing.assert_allclose(information_matrix(cp, x0, priors), J.T @ J, rtol=1e-10, atol=1e-8)
    assert evaluate_cost(cp, x0, priors) == pytest.approx(0.5 * r0 @ r0, rel=1e-12)


def test_gradient_vanishes_at_solution_and_warm_start_stops_at_once():
    truth, ms = scene(6, n=6)
    free = tuple(range(2, 7))
    cp = compile_problem(Problem(free, frozenset({1}), ms, CAMERA))
    res = solve(cp, truth, params=TIGHT)
    st = {**res.states, 1: truth[1]}
    g = jacobian(cp, st).T @ residuals(cp, st)
    step = np.linalg.solve(information_matrix(cp, st), g)     # Gauss-Newton step left to take
    assert np.abs(step).max() < 1e-6      # floor: sqrt(eps * cost / smallest eigenvalue) ~ 1e-7
    assert np.abs(g).max() < 1e-3 * np.abs(jacobian(cp, truth).T @ residuals(cp, truth)).max()
    again = solve(cp, st, params=LMParams())
    assert again.converged and again.iterations <= 2
    assert again.cost == pytest.approx(res.cost, rel=1e-9)


def test_fixed_states_are_held_and_change_the_solution():
    truth, ms = scene(7, n=6)
    nbm = ms.touching(3, {1, 2, 4, 5, 6})
    cp = compile_problem(Problem((3,), frozenset({1, 2, 4, 5, 6}), nbm, CAMERA))
    a = solve(cp, truth)
    assert set(a.states) == {3}
    moved = dict(truth)
    shift = np.array([0.7, -0.3, 0.2])
    for i in (1, 2, 4, 5, 6):
        moved[i] = Pose(truth[i].R, truth[i].t + shift)
    b = solve(cp, moved)                    # same compiled problem, neighbours' new broadcast states
    np.testing.assert_allclose(b.states[3].t - a.states[3].t, shift, atol=0.05)
    assert a.cost == pytest.approx(b.cost, rel=1e-3, abs=1e-6)   # ranges only see differences; vision sees rotation


def test_prior_alone_pins_the_pose():
    ms = MeasurementSet()
    cp = compile_problem(Problem((2,), frozenset(), ms, CAMERA, prior_ids=(2,)))
    target = Pose(so3_exp(np.array([0.3, -2.0, 1.0])), np.array([1.0, 2.0, 3.0]))
    res = solve(cp, {2: Pose.identity()}, [PosePrior(2, target, 0.1, 0.1)], TIGHT)
    assert res.cost < 1e-20
    np.testing.assert_allclose(res.states[2].t, target.t, atol=1e-10)
    np.testing.assert_allclose(res.states[2].R, target.R, atol=1e-10)


def test_gauge_free_problem_reaches_the_rooted_cost():
    truth, ms = scene(8, n=6)
    init = perturb(np.random.default_rng(3), truth, range(2, 7), 0.03, 0.3)
    rooted = solve(compile_problem(Problem(tuple(range(2, 7)), frozenset({1}), ms, CAMERA)), init, params=TIGHT)
    free = solve(compile_problem(Problem(tuple(range(1, 7)), frozenset(), ms, CAMERA)), init, params=TIGHT)
    assert free.cost == pytest.approx(rooted.cost, rel=1e-7)


@pytest.mark.parametrize("loss", ["huber", "cauchy"])
def test_robust_loss_reduces_an_outliers_influence(loss):
    truth, ms = scene(2, n=6, noise=False, cv_chain=True)
    bad = ms.ranges[0]
    ms.ranges[0] = Range(bad.i, bad.j, bad.d_m + 8.0, bad.sigma_m)     # an 80-sigma outlier
    free = tuple(range(2, 7))
    init = perturb(np.random.default_rng(4), truth, free, 0.01, 0.1)

    def err(robust):
        cp = compile_problem(Problem(free, frozenset({1}), ms, CAMERA, robust=robust))
        res = solve(cp, init, params=TIGHT)
        assert res.converged
        return max(np.linalg.norm(res.states[i].t - truth[i].t) for i in free), cp, res

    e_plain, _, _ = err(None)
    e_rob, cp, res = err(loss)
    assert e_rob < 0.2 * e_plain
    # The robust cost is below the quadratic one at the same point (outlier capped).
    st = {**res.states, 1: truth[1]}
    r = residuals(cp, st)
    assert evaluate_cost(cp, st) < 0.5 * r @ r


def test_huber_cost_formula():
    ms = MeasurementSet([Range(1, 2, 10.0, 1.0)])
    cp = compile_problem(Problem((2,), frozenset({1}), ms, CAMERA, robust="huber", robust_k=1.0))
    st = {1: Pose.identity(), 2: Pose(np.eye(3), np.array([13.0, 0, 0]))}   # whitened error 3
    assert evaluate_cost(cp, st) == pytest.approx(0.5 * (2 * 1.0 * 3.0 - 1.0))
    st[2] = Pose(np.eye(3), np.array([10.5, 0, 0]))
    assert evaluate_cost(cp, st) == pytest.approx(0.5 * 0.25)


def test_bad_problems_raise_value_error():
    truth, ms = scene(0, n=4)
    with pytest.raises(ValueError, match="outside free"):
        Problem((2, 3), frozenset({1}), ms, CAMERA)
    with pytest.raises(ValueError, match="both free and fixed"):
        Problem((1, 2, 3, 4), frozenset({1}), ms, CAMERA)
    with pytest.raises(ValueError, match="prior_ids"):
        Problem((2, 3, 4), frozenset({1}), ms, CAMERA, prior_ids=(1,))
    with pytest.raises(ValueError, match="robust"):
        Problem((2, 3, 4), frozenset({1}), ms, CAMERA, robust="l1")
    cp = compile_problem(Problem((2, 3, 4), frozenset({1}), ms, CAMERA, prior_ids=(2,)))
    with pytest.raises(ValueError, match="no state"):
        solve(cp, {i: truth[i] for i in (2, 3, 4)}, [PosePrior(2, truth[2], 0.1, 0.1)])
    with pytest.raises(ValueError, match="exactly one prior"):
        solve(cp, truth, [])
