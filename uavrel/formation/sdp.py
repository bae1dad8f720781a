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

Solver: Clarabel by default, because it was faster here at the same answers. Measured on
2 shared cores (cvxpy + Clarabel vs SCS, L1 + reg, wall time per solve incl. compile):
50-node static graph at R = 50 m: 3.3 s vs 4.3 s; same topology at R = 75 m: 2.7 s vs
4.1 s; 29-node tracking graph (100 m cube, R = 45 m): 0.27 s vs 0.41 s. Errors after
SMACOF agreed within 1 m. Clarabel sometimes reports "optimal_inaccurate" (as
BASELINES.md 4.3 also saw); the answers still matched SCS. SCS stays selectable
(``solver="SCS"``).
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
from uavrel.formation.stress import smacof

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SdpConfig:
    form: str = "l1reg"           # "l1reg" | "mvu"
    lam: float = 0.1              # spread weight of l1reg (lambda >= 1 is unbounded)
    solver: str = "CLARABEL"      # "CLARABEL" | "SCS"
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
    n = g.n
    if n < 4 or g.m == 0:
        X = mds_map(n, g.edges, g.d_m)
        return SdpResult(X, "trivial", X)
    scale = float(np.median(g.d_m))           # solve in units of the median range: better conditioning
    d2 = (g.d_m / scale) ** 2
    G = cp.Variable((n, n), PSD=True)
    q = _selection(n, g.edges) @ cp.vec(G, order="F")
    cons = [cp.sum(G) == 0]
    if cfg.form == "mvu":
        prob = cp.Problem(cp.Maximize(cp.trace(G)), cons + [q <= d2])
    elif cfg.form == "l1reg":
        prob = cp.Problem(cp.Minimize(cp.norm1(q - d2) - cfg.lam / n * cp.trace(G)), cons)
    else:
        raise ValueError(f"unknown SDP form {cfg.form!r} (l1reg, mvu)")
    try:
        with warnings.catch_warnings():
            # cvxpy warns "Solution may be inaccurate" for optimal_inaccurate; the status is
            # returned instead (SdpResult.status) and the benchmarks count it per table
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            prob.solve(solver=cfg.solver)
        status = str(prob.status)
        Gv = G.value
    except cp.error.SolverError as exc:          # fall back rather than lose the run
        log.warning("SDP solver failed (%s); using MDS-MAP", exc)
        status, Gv = "solver_error", None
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
