"""Levenberg-Marquardt on (SO(3) x R^3)^n for a :class:`~uavrel.graph.problem.CompiledProblem`.

Cost ``F = 0.5 * sum_f rho(||r_f||^2)`` over whitened factor residuals ``r_f``, with
``rho(s) = s`` without a robust loss, Huber ``rho(s) = s if sqrt(s) <= k else 2k sqrt(s) - k^2``,
or Cauchy ``rho(s) = k^2 log(1 + s/k^2)``; the robust Hessian is the IRLS one,
``J^T W J`` with ``W = rho'(||r_f||^2)``. Steps retract on the right, ``R <- R Exp(dtheta)``,
``t <- t + dt``.

Damping is Marquardt's (``H + lambda * diag(H)``, the diagonal clamped below at
``diag_min`` so unobserved directions stay solvable) with Nielsen's update of lambda; a step
is accepted only if it lowers the cost. Linear algebra: a dense Cholesky
(``scipy.linalg.cho_factor``) when ``dof <= DENSE_MAX_DOF`` (chosen at compile time; dense is
faster there, see tools/bench_solver.py), otherwise SuperLU (``scipy.sparse.linalg.splu``,
symmetric mode, minimum-degree ordering on A^T + A) on the sparse CSC assembly.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from uavrel.graph.measurements import PosePrior
from uavrel.graph.problem import Block, CompiledProblem
from uavrel.lie import Pose, so3_exp
from uavrel.workmeter import charge

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LMParams:
    """Levenberg-Marquardt settings. An iteration is one damped linear solve (trial step).

    Stops, converged, when: an accepted step lowers the cost by at most ``cost_rel_tol``
    times the cost before it, or the damped linear model predicts no more than that; the step's largest component (rad or m) is at most
    ``step_tol``; or the gradient's largest component is at most ``gradient_tol`` (cost units
    per rad or m). Stops, not converged, after ``max_iterations`` or when lambda exceeds
    ``lambda_max`` (no step lowers the cost). For warm-started local solves a looser
    ``cost_rel_tol`` (1e-6) and ``max_iterations`` of 2-3 are sensible.
    """

    max_iterations: int = 50
    cost_rel_tol: float = 1e-10
    step_tol: float = 1e-10
    gradient_tol: float = 1e-10
    lambda_init: float = 1e-4
    lambda_max: float = 1e14
    diag_min: float = 1e-6


@dataclass
class LMResult:
    """Free states after the solve (id -> Pose), the cost before and after, and why it stopped."""

    states: dict[int, Pose]
    cost: float
    initial_cost: float
    iterations: int
    converged: bool
    status: str


# ----------------------------------------------------------------------------- robust loss


def _rho_weight(s2: np.ndarray, loss: str | None, k: float) -> tuple[np.ndarray, np.ndarray | None]:
    """rho(s2) and the IRLS weight rho'(s2) per factor (weight None = all ones)."""
    if loss is None:
        return s2, None
    if loss == "huber":
        s = np.sqrt(s2)
        inl = s <= k
        return np.where(inl, s2, 2.0 * k * s - k * k), np.where(inl, 1.0, k / np.maximum(s, 1e-300))
    q = s2 / (k * k)                                   # cauchy
    return k * k * np.log1p(q), 1.0 / (1.0 + q)


def _cost_weights(cp: CompiledProblem, blocks: list[Block], evals) -> tuple[float, list[np.ndarray | None]]:
    p = cp.problem
    cost = 0.0
    weights: list[np.ndarray | None] = []
    for b, (r, _) in zip(blocks, evals):
        s2 = np.einsum("mk,mk->m", r, r)
        if b.robust:
            rho, w = _rho_weight(s2, p.robust, p.robust_k)
        else:
            rho, w = s2, None
        cost += 0.5 * float(rho.sum())
        weights.append(w)
    return cost, weights


# ----------------------------------------------------------------------------- public API


def evaluate_cost(cp: CompiledProblem, states: Mapping[int, Pose], priors: Sequence[PosePrior] = ()) -> float:
    """F at ``states`` (free and fixed ids), robust loss included."""
    blocks = cp.with_priors(priors)
    R, t = cp.gather(states)
    return _cost_weights(cp, blocks, cp.evaluate(blocks, R, t, jac=False))[0]


def residuals(cp: CompiledProblem, states: Mapping[int, Pose], priors: Sequence[PosePrior] = ()) -> np.ndarray:
    """Stacked whitened residuals (no robust loss), block order: ranges, detections, common-view
    rotations, common-view translations, relative poses, priors; factor-major within a block."""
    blocks = cp.with_priors(priors)
    R, t = cp.gather(states)
    ev = cp.evaluate(blocks, R, t, jac=False)
    return np.concatenate([r.ravel() for r, _ in ev]) if ev else np.zeros(0)


def jacobian(cp: CompiledProblem, states: Mapping[int, Pose], priors: Sequence[PosePrior] = ()) -> sp.csr_matrix:
    """d residuals / d tangent of the free poses ([dtheta, dt] per free id, in ``free`` order)."""
    blocks = cp.with_priors(priors)
    R, t = cp.gather(states)
    rows, cols, vals = [], [], []
    off = 0
    for b, (r, J) in zip(blocks, cp.evaluate(blocks, R, t, jac=True)):
        m, k, a6 = J.shape
        rr = off + np.arange(m * k).reshape(m, k)
        rr = np.broadcast_to(rr[:, :, None], (m, k, a6))
        cc = np.broadcast_to(b.cols[:, None, :], (m, k, a6))
        keep = cc >= 0
        rows.append(rr[keep]); cols.append(cc[keep]); vals.append(J[keep])
        off += m * k
    if not rows:
        return sp.csr_matrix((0, cp.dof))
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(off, cp.dof))


def information_matrix(cp: CompiledProblem, states: Mapping[int, Pose], priors: Sequence[PosePrior] = ()) -> np.ndarray:
    """Dense J^T W J over the free tangent (W = robust IRLS weights at ``states``; J^T J without a loss)."""
    blocks = cp.with_priors(priors)
    R, t = cp.gather(states)
    ev = cp.evaluate(blocks, R, t, jac=True)
    _, w = _cost_weights(cp, blocks, ev)
    h, _ = cp.assemble(blocks, ev, w)
    H = cp.h_matrix(h)
    return H if cp.dense else H.toarray()


def _solve_damped(cp: CompiledProblem, h: np.ndarray, g: np.ndarray, lam: float, diag_min: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Solve (H + lam D) x = -g; returns (x, D) or None if the factorisation fails."""
    if cp.dense:
        charge("dense_solve")
        charge("dense_dof3", cp.dof ** 3 / 1000.0)
        d = np.maximum(np.diagonal(h), diag_min)
        A = h + np.diag(lam * d)
        try:
            c = sla.cho_factor(A, lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            return None
        return sla.cho_solve(c, -g, check_finite=False), d
    charge("sparse_solve")
    charge("sparse_nnz", cp.h_size / 1000.0)
    d = np.maximum(h[cp.diag_pos], diag_min)
    data = h.copy()
    data[cp.diag_pos] += lam * d
    A = sp.csc_matrix((data, cp.csc_indices, cp.csc_indptr), shape=(cp.dof, cp.dof))
    try:
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    except RuntimeError:
        return None
    x = lu.solve(-g)
    if not np.all(np.isfinite(x)):
        return None
    return x, d


def solve(
    cp: CompiledProblem,
    states: Mapping[int, Pose],
    priors: Sequence[PosePrior] = (),
    params: LMParams = LMParams(),
) -> LMResult:
    """Minimise F over the free poses from ``states`` (which must also hold every fixed id).

    Returns only the free ids in ``result.states``.
    """
    charge("lm_solve")
    blocks = cp.with_priors(priors)
    R, t = cp.gather(states)
    nf = cp.n_free
    evals = cp.evaluate(blocks, R, t, jac=True)
    cost, weights = _cost_weights(cp, blocks, evals)
    initial = cost
    if nf == 0 or not blocks:
        return LMResult(cp.scatter(R, t), cost, initial, 0, True, "nothing_to_solve")
    h, g = cp.assemble(blocks, evals, weights)
    lam, nu = params.lambda_init, 2.0
    it, status, converged = 0, "max_iterations", False
    while True:
        if np.max(np.abs(g)) <= params.gradient_tol:
            status, converged = "gradient_tol", True
            break
        if it >= params.max_iterations:
            break
        if lam > params.lambda_max:
            status = "lambda_max"
            break
        it += 1
        sol = _solve_damped(cp, h, g, lam, params.diag_min)
        if sol is None:
            lam *= nu
            nu *= 2.0
            continue
        dx, d = sol
        if np.max(np.abs(dx)) <= params.step_tol:
            status, converged = "step_tol", True
            break
        predicted = 0.5 * float(dx @ (lam * d * dx - g))
        if predicted <= params.cost_rel_tol * cost:
            # Even the linear model gains nothing measurable: stationary to the requested accuracy
            # (avoids a train of steps rejected on rounding noise at the optimum).
            status, converged = "cost_tol", True
            break
        dx6 = dx.reshape(nf, 6)
        R_new = R.copy()
        t_new = t.copy()
        R_new[:nf] = R[:nf] @ so3_exp(dx6[:, :3])
        t_new[:nf] += dx6[:, 3:]
        ev_new = cp.evaluate(blocks, R_new, t_new, jac=True)
        cost_new, w_new = _cost_weights(cp, blocks, ev_new)
        if cost_new < cost:
            gain = (cost - cost_new) / predicted
            drop = cost - cost_new
            prev = cost
            R, t, cost, evals, weights = R_new, t_new, cost_new, ev_new, w_new
            h, g = cp.assemble(blocks, evals, weights)
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
            nu = 2.0
            if drop <= params.cost_rel_tol * prev:
                status, converged = "cost_tol", True
                break
        else:
            lam *= nu
            nu *= 2.0
    log.debug("LM %s after %d iterations: cost %.6g -> %.6g", status, it, initial, cost)
    return LMResult(cp.scatter(R, t), cost, initial, it, converged, status)
