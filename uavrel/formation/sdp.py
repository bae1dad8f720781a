"""SDP baseline: anchor-free semidefinite relaxation of range-only localisation in 3-D
(Biswas-Ye 2004 / So-Ye 2006 lifted to a Gram matrix; BASELINES.md 4.2-4.3).

    G = X^T X  (n x n, PSD),  1^T G 1 = 0 (centred),  q_ij(G) = G_ii + G_jj - 2 G_ij
    L1 + reg:  min  sum_E |q_ij(G) - d_ij^2|  -  (lambda / n) trace(G)      (default)
    MVU:       max  trace(G)   s.t.  q_ij(G) <= d_ij^2

The trace term spreads the points (Biswas et al. 2006, maximum-variance unfolding); without
it the relaxation folds into high rank on sparse graphs. Read-out: the top three
eigenpairs of G (the relaxation as So and Ye [33] state it; ``refine_iters=0``, the default and
the benchmarks' ``sdp``), optionally followed by SMACOF on the measured edges (BASELINES.md
recommends it; ours, the benchmarks' labelled ``sdp+smacof``, ``SDP_REFINE_ITERS``). The edge
quantities are one sparse selection matrix applied to vec(G), so cvxpy compiles in one go.

Solver: by default the L1 + reg program goes to :mod:`uavrel.formation.sdp_ipm`, an interior-point
method built on the program's structure (rank-one constraints, the centring constraint removed by
facial reduction): the same program, 3-4 times cheaper than Clarabel on the 2018 paper's tracking
graphs and 30-50 times on its static ones (``python tools/profile_sdp.py`` prints both side by
side). Its objective agrees with Clarabel's to about 1e-7 relative; the read-out can differ where
the program is nearly flat (sparse static graphs), as two correct solvers' answers do there. Should
it not converge, the solve falls back on cvxpy + Clarabel (logged). ``solver="CLARABEL"`` (cvxpy +
Clarabel for both forms; the MVU form always goes there) and ``solver="SCS"`` stay selectable.
Clarabel sometimes reports "optimal_inaccurate" (as BASELINES.md 4.3 also saw); the structured
solver reports it when its steps stall within a relative gap of 1e-6.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from uavrel.formation.mds import mds_map
from uavrel.formation.rangegraph import RangeGraph
from uavrel.formation.sdp_ipm import solve_l1reg
from uavrel.formation.stress import smacof

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SdpConfig:
    form: str = "l1reg"           # "l1reg" | "mvu"
    lam: float = 0.1              # spread weight of l1reg (unbounded once lambda / n exceeds the
    #                               graph's algebraic connectivity: the dual is then infeasible)
    solver: str = "IPM"           # "IPM" (sdp_ipm, L1 + reg only) | "CLARABEL" | "SCS" (through cvxpy)
    refine_iters: int = 0         # SMACOF after the read-out (0 = off: the relaxation alone)
    refine_tol: float = 1e-9


#: the SMACOF of the labelled ``sdp+smacof`` variant
SDP_REFINE_ITERS = 300


@dataclass(frozen=True)
class SdpResult:
    positions: np.ndarray
    status: str
    raw_positions: np.ndarray     # before SMACOF


def _selection(n: int, edges: np.ndarray) -> sp.csr_matrix:
    """(m, n^2) matrix with q = M vec(G) (column-major vec)."""
    m = len(edges)
    i, j = edges[:, 0], edges[:, 1]
    rows = np.repeat(np.arange(m), 4)
    cols = np.stack([i + n * i, j + n * j, i + n * j, j + n * i], axis=1).ravel()
    vals = np.tile([1.0, 1.0, -1.0, -1.0], m)
    return sp.csr_matrix((vals, (rows, cols)), shape=(m, n * n))


def sdp(g: RangeGraph, cfg: SdpConfig = SdpConfig()) -> SdpResult:
    """Positions (g.n, 3) of a connected range graph, up to a rigid motion and reflection."""
    if cfg.form not in ("l1reg", "mvu"):
        raise ValueError(f"unknown SDP form {cfg.form!r} (l1reg, mvu)")
    n = g.n
    if n < 4 or g.m == 0:
        X = mds_map(n, g.edges, g.d_m)
        return SdpResult(X, "trivial", X)
    scale = float(np.median(g.d_m))           # solve in units of the median range: better conditioning
    d2 = (g.d_m / scale) ** 2
    status, Gv = "", None
    if cfg.solver == "IPM" and cfg.form == "l1reg":
        res = solve_l1reg(n, g.edges, d2, cfg.lam / n)
        if res is not None:
            status, Gv = ("optimal" if res.accurate else "optimal_inaccurate"), res.G
        else:
            log.info("structured SDP solve did not converge (n %d, m %d); solving with Clarabel", n, g.m)
    if Gv is None:
        status, Gv = _cvxpy_solve(n, g, d2, cfg, "CLARABEL" if cfg.solver == "IPM" else cfg.solver)
    if Gv is None:
        X0 = mds_map(n, g.edges, g.d_m)
    else:
        vals, vecs = np.linalg.eigh((Gv + Gv.T) / 2)
        top = np.argsort(vals)[::-1][:3]
        X0 = vecs[:, top] * np.sqrt(np.clip(vals[top], 0, None)) * scale
    X = X0
    if cfg.refine_iters > 0:
        X, _ = smacof(X0, g.edges, g.d_m, max_iter=cfg.refine_iters, rel_tol=cfg.refine_tol)
    return SdpResult(X, status, X0)


def _cvxpy_solve(n: int, g: RangeGraph, d2: np.ndarray, cfg: SdpConfig, solver: str) -> tuple[str, np.ndarray | None]:
    """The program through cvxpy and a general conic solver: (status, Gram matrix or None)."""
    G = cp.Variable((n, n), PSD=True)
    q = _selection(n, g.edges) @ cp.vec(G, order="F")
    cons = [cp.sum(G) == 0]
    if cfg.form == "mvu":
        prob = cp.Problem(cp.Maximize(cp.trace(G)), cons + [q <= d2])
    else:
        prob = cp.Problem(cp.Minimize(cp.norm1(q - d2) - cfg.lam / n * cp.trace(G)), cons)
    try:
        with warnings.catch_warnings():
            # cvxpy warns "Solution may be inaccurate" for optimal_inaccurate; the status is
            # returned instead (SdpResult.status) and the benchmarks count it per table
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            prob.solve(solver=solver)
        return str(prob.status), G.value
    except cp.error.SolverError as exc:          # fall back rather than lose the run
        log.warning("SDP solver failed (%s); using MDS-MAP", exc)
        return "solver_error", None
