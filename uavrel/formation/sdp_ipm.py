"""A primal-dual interior-point solver for the SDP baseline's program, built on its structure.

The SDP baseline (:mod:`uavrel.formation.sdp`) solves

    min  sum_k |a_k^T G a_k - d_k^2|  -  mu trace(G)   s.t.  1^T G 1 = 0,  G PSD,

with a_k = e_i - e_j for the k-th measured range (i, j). A general conic solver (Clarabel, through
cvxpy) treats G as n(n+1)/2 unknowns and factorises a KKT system with a dense block of that
size every iteration: at 50 nodes a 1275-square block, most of a 2018-table's CPU. Two facts of
this program make it far cheaper (the structure DSDP exploits for sensor-network SDPs):

- every constraint matrix a_k a_k^T is rank one, so the Schur complement of the Newton system
  is M = (F^T Y F) o (F^T Z^-1 F) + diag(...) -- an m-square matrix (m ranges) built from two
  n-by-m products, instead of a factorisation in the n^2 space;
- the centring constraint forces G 1 = 0, so G = V Y V^T with V an orthonormal basis of the
  complement of 1 and Y PSD of size n-1 (facial reduction). The constraint then holds exactly,
  the program has strictly feasible points (a general solver's homogeneous embedding copes with
  the missing interior; a path-following method needs it), and a_k maps to f_k = V^T a_k while
  trace(G) = trace(Y).

With the L1 term split as a_k^T G a_k - d_k^2 = u_k - v_k (u, v >= 0) the program is a standard-form
SDP (block Y, LP blocks u, v; m equalities), and its dual reads

    max  d^T y   s.t.  Z = -mu I - F diag(y) F^T  PSD,   -1 <= y <= 1,

so w = -y weights the graph's Laplacian (restricted to the complement of 1) to at least mu I: the
dual is strictly feasible when the graph is connected and mu is below the algebraic connectivity.
The method is the infeasible primal-dual path-following one with the HKM search direction and
Mehrotra's predictor-corrector (as SDPT3 runs it), from SDPT3's starting point, with one step
length for primal and dual (separate ones let the dual lag and stall on some tracking graphs), stopped
at a relative gap of 1e-7 (see :func:`solve_l1reg`) and a relative infeasibility of 1e-8. It returns
``None`` when it does not converge (the caller then falls back on the general solver), never a
half-solved matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla


@dataclass(frozen=True)
class IpmResult:
    G: np.ndarray            # (n, n) Gram matrix, centred (G 1 = 0 to rounding)
    iterations: int
    gap: float               # relative duality gap at the stop
    infeasibility: float     # largest relative primal / dual residual at the stop
    primal_objective: float
    accurate: bool           # converged to GAP_TOL (False: stalled within STALL_GAP_TOL)


def _complement_basis(n: int) -> np.ndarray:
    """Orthonormal (n, n-1) basis of the vectors orthogonal to 1 (the Householder reflector that
    maps 1/sqrt(n) to e_1, minus its first column: exact and cheap)."""
    e = np.ones(n) / np.sqrt(n)
    w = e.copy()
    w[0] += 1.0                          # w = e + e_1 (e_1 . e > 0, so no cancellation)
    H = np.eye(n) - np.outer(w, w) / w[0]
    return H[:, 1:]


def _max_step(X: np.ndarray, dX: np.ndarray) -> float:
    """Largest a <= 1 with X + a dX PSD (X positive definite), from the eigenvalues of
    L^-1 dX L^-T with X = L L^T."""
    L = np.linalg.cholesky(X)
    Li_dX = sla.solve_triangular(L, dX, lower=True)
    S = sla.solve_triangular(L, Li_dX.T, lower=True)
    lam = np.linalg.eigvalsh((S + S.T) / 2)[0]
    return 1.0 if lam >= -1.0 else -1.0 / lam


def _lp_step(x: np.ndarray, dx: np.ndarray) -> float:
    neg = dx < 0
    return 1.0 if not neg.any() else min(1.0, float(np.min(-x[neg] / dx[neg])))


#: the fraction of the largest feasible step taken (SDPT3's is 0.98 at most)
STEP = 0.98
#: relative duality gap |p - d| / (1 + |p| + |d|) and relative infeasibility of a converged solve
GAP_TOL = 1e-7
FEAS_TOL = 1e-8
#: a solve whose steps stall (both below 1e-3 twice running) is accepted, as inaccurate, if it
#: is this close
STALL_GAP_TOL = 1e-6


def solve_l1reg(n: int, edges: np.ndarray, d2: np.ndarray, mu: float,
                max_iter: int = 100) -> IpmResult | None:
    """The program above for ``n`` nodes, ``edges`` (m, 2) and squared ranges ``d2`` (m,) in the
    caller's units; ``mu`` is the spread weight (lambda / n). ``None`` when it does not converge in
    ``max_iter`` iterations (an unbounded program, or a numerical breakdown).

    Why the gap tolerance is 1e-7 and not Clarabel's 1e-8: in double precision the HKM steps stall
    at a relative gap of about 3-6e-8 on these optima (the Gram matrix has rank 3 of n - 1, so Y's
    and Z's condition numbers reach 1e11 and the products Y dZ Z^-1 lose the digits); the objective
    then agrees with Clarabel's to about 1e-7 relative."""
    m = len(edges)
    V = _complement_basis(n)
    F = V[edges[:, 0]] - V[edges[:, 1]]                 # (m, n-1): row k is f_k^T = (e_i - e_j)^T V
    F = F.T.copy()                                      # (p, m)
    p = n - 1
    b = np.asarray(d2, dtype=float)
    I = np.eye(p)
    # start: SDPT3's default point, xi I and eta I, large enough to sit well inside both cones
    # whatever the data's scale (||A_k||_F = ||f_k||^2 = 2 for every range)
    xi = max(10.0, np.sqrt(p), p * float(np.max((1.0 + np.abs(b)) / 3.0)))
    eta = max(10.0, np.sqrt(p), mu * np.sqrt(p), 2.0)
    Y = xi * I
    Z = eta * I
    u = np.full(m, xi)
    v = np.full(m, xi)
    y = np.zeros(m)
    su = np.full(m, eta)
    sv = np.full(m, eta)
    nb = 1.0 + np.linalg.norm(b)
    nc = 1.0 + np.sqrt(mu * mu * p + 2 * m)
    gap = infeas = np.inf
    stalled = 0
    for it in range(max_iter + 1):
        FY = Y @ F                                       # (p, m)
        AY = np.einsum("ij,ij->j", F, FY)                # a_k^T G a_k = f_k^T Y f_k
        rp = b - (AY - u + v)
        Rd = -mu * I - (F * y) @ F.T - Z
        rdu = 1.0 + y - su
        rdv = 1.0 - y - sv
        pobj = float(u.sum() + v.sum() - mu * np.trace(Y))
        dobj = float(b @ y)
        gap = abs(pobj - dobj) / (1.0 + abs(pobj) + abs(dobj))
        infeas = max(np.linalg.norm(rp) / nb,
                     np.sqrt(np.linalg.norm(Rd) ** 2 + rdu @ rdu + rdv @ rdv) / nc)
        if gap < GAP_TOL and infeas < FEAS_TOL:
            return IpmResult(V @ Y @ V.T, it, gap, infeas, pobj, True)
        if stalled >= 2:
            if gap < STALL_GAP_TOL and infeas < 10 * FEAS_TOL:
                return IpmResult(V @ Y @ V.T, it, gap, infeas, pobj, False)
            return None
        if it == max_iter or not np.isfinite(gap):
            return None
        try:
            # both factors of the Schur product as Gram matrices of Cholesky-scaled F, so that M is
            # positive semidefinite to rounding (the Schur product theorem) near the optimum too
            Ly = np.linalg.cholesky(Y)
            Rz = np.linalg.cholesky(Z)
            LF = Ly.T @ F
            RF = sla.solve_triangular(Rz, F, lower=True, check_finite=False)
            Rzi = sla.solve_triangular(Rz, I, lower=True, check_finite=False)
            Zi = Rzi.T @ Rzi
            M = (LF.T @ LF) * (RF.T @ RF)
            M[np.diag_indices(m)] += u / su + v / sv
            cho = sla.cho_factor(M, lower=True, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return None
        mu_c = (np.sum(Y * Z) + u @ su + v @ sv) / (p + 2 * m)

        def direction(Rc: np.ndarray, rcu: np.ndarray, rcv: np.ndarray):
            """The Newton step that closes the primal and dual residuals and whose linearised
            complementarity is dY Z + Y dZ = Rc, du su + u dsu = rcu, dv sv + v dsv = rcv."""
            # dY = (Rc - Y dZ) Z^-1, symmetrised; dZ = Rd - F diag(dy) F^T
            T = (Rc - Y @ Rd) @ Zi                       # the dy-free part of dY
            h = np.einsum("ij,ij->j", F, T @ F)          # a_k^T (that part) a_k
            # du = (rcu - u dsu) / su with dsu = rdu + dy; dv likewise with dsv = rdv - dy
            g = -(rcu - u * rdu) / su + (rcv - v * rdv) / sv
            dy = sla.cho_solve(cho, rp - h - g, check_finite=False)
            dZ = Rd - (F * dy) @ F.T
            dY = (Rc - Y @ dZ) @ Zi
            dY = (dY + dY.T) / 2
            dsu = rdu + dy
            dsv = rdv - dy
            du = (rcu - u * dsu) / su
            dv = (rcv - v * dsv) / sv
            return dY, dZ, dy, du, dv, dsu, dsv

        def steps(d) -> tuple[float, float]:
            dY, dZ, _, du, dv, dsu, dsv = d
            ap = min(_max_step(Y, dY), _lp_step(u, du), _lp_step(v, dv))
            ad = min(_max_step(Z, dZ), _lp_step(su, dsu), _lp_step(sv, dsv))
            return ap, ad

        try:
            YZ = Y @ Z
            aff = direction(-YZ, -u * su, -v * sv)       # predictor: sigma = 0
            ap, ad = steps(aff)
            dY, dZ, _, du, dv, dsu, dsv = aff
            mu_aff = (np.sum((Y + ap * dY) * (Z + ad * dZ)) + (u + ap * du) @ (su + ad * dsu)
                      + (v + ap * dv) @ (sv + ad * dsv)) / (p + 2 * m)
            sigma = min(1.0, max(0.0, mu_aff / mu_c)) ** 3
            d = direction(sigma * mu_c * I - YZ - dY @ dZ, sigma * mu_c - u * su - du * dsu,
                          sigma * mu_c - v * sv - dv * dsv)
            ap, ad = steps(d)
        except np.linalg.LinAlgError:
            return None
        ap = ad = min(1.0, STEP * min(ap, ad))
        stalled = stalled + 1 if max(ap, ad) < 1e-3 else 0
        dY, dZ, dy, du, dv, dsu, dsv = d
        Y = Y + ap * dY
        u = u + ap * du
        v = v + ap * dv
        Z = Z + ad * dZ
        y = y + ad * dy
        su = su + ad * dsu
        sv = sv + ad * dsv
        Y = (Y + Y.T) / 2
        Z = (Z + Z.T) / 2
    return None
