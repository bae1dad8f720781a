"""Block Gauss--Seidel (and Jacobi) on a linear least-squares problem whose blocks are robots.

Both DGS stages (BASELINES.md 1.2 and 1.3) are ``min ||A x - B||^2`` with ``x`` of ``cols`` rows and
``B``'s column count of right-hand sides. Every column belongs to one robot and every row to one
edge (or prior) whose ends are owned by at most two robots. Robot ``a``'s update minimises the
cost over its own columns with everyone else's fixed at the newest values it has, which needs
only its neighbours' separator values -- what DGS sends.

Flagged initialisation (BASELINES.md 1.4): within a stage a robot uses a separator row only if the
robot at its other end has updated at least once in that stage; a robot with no such neighbour
(and no prior row) skips its update. Stopping (1.5): after a sweep that is not the first, if every
robot's change (Euclidean norm of its own block's update) is at most ``eta``; else after
``max_sweeps`` sweeps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: Added to the diagonal of a robot's normal matrix so that a block with a direction no kept row
#: reaches (possible only with flagged initialisation) still factors; relative effect ~1e-12.
RIDGE = 1e-12


@dataclass(frozen=True)
class GsParams:
    """One stage's settings (BASELINES.md section 8 defaults)."""

    eta: float = 0.1
    max_sweeps: int = 1000
    gamma: float = 1.0                 # relaxation: 1 is Gauss--Seidel, otherwise SOR / JOR
    update: str = "gs"                 # "gs" (commit at once, incUpdate) | "jacobi" (postUpdate)
    flagged_init: bool = True

    def __post_init__(self) -> None:
        if self.update not in ("gs", "jacobi"):
            raise ValueError(f"unknown update {self.update!r}; expected gs or jacobi")
        bad = [f"{name} {val!r} ({rule})" for name, val, ok, rule in (
            ("eta", self.eta, self.eta >= 0, "need >= 0"),
            ("max_sweeps", self.max_sweeps, self.max_sweeps >= 1, "need >= 1"),
            ("gamma", self.gamma, self.gamma > 0, "need > 0")) if not ok]
        if bad:
            raise ValueError("; ".join(bad))


@dataclass(frozen=True)
class BlockProblem:
    """``min ||A x - B||^2`` with robot-owned columns and rows tagged by the robots at their ends."""

    A: sp.csr_matrix                   # (rows, cols)
    B: np.ndarray                      # (rows, k)
    col_owner: np.ndarray              # (cols,) robot of each column
    row_ends: np.ndarray               # (rows, 2) robots at the two ends of each row's edge (a prior: twice its robot)
    robots: int


@dataclass
class SweepRecord:
    """One sweep: who updated, the change of each robot (inf if it skipped), their normal matrices'
    nonzeros (what a robot's solve costs)."""

    updated: list[int]
    change: dict[int, float]
    nnz: dict[int, int]


@dataclass
class GsResult:
    x: np.ndarray
    sweeps: int
    converged: bool
    records: list[SweepRecord] = field(default_factory=list)


class _RobotSystem:
    """Robot ``a``'s rows, split into its own columns (factored) and everybody else's."""

    def __init__(self, P: BlockProblem, a: int, usable: frozenset[int]) -> None:
        ends = P.row_ends
        mine = (ends[:, 0] == a) | (ends[:, 1] == a)
        other = np.where(ends[:, 0] == a, ends[:, 1], ends[:, 0])
        keep = mine & ((other == a) | np.isin(other, list(usable)))
        self.rows = np.flatnonzero(keep)
        self.cols = np.flatnonzero(P.col_owner == a)
        sub = P.A[self.rows].tocsc()
        own = np.zeros(P.A.shape[1], dtype=bool)
        own[self.cols] = True
        A_own = sub[:, self.cols]
        N = (A_own.T @ A_own).tocsc()
        self.nnz = int(N.nnz)
        self.lu = spla.splu((N + RIDGE * sp.identity(N.shape[0], format="csc")).tocsc())
        # the normal equations' right-hand side A_own^T (B - A_oth x) = c - M x; M is nonzero only
        # in the neighbours' separator columns, so a sweep's product is small
        self.c = np.asarray(A_own.T @ P.B[self.rows])
        self.M = (A_own.T @ (sub @ sp.diags((~own).astype(float)))).tocsr()
        self.M.eliminate_zeros()

    def solve(self, x: np.ndarray) -> np.ndarray:
        """The minimiser over the robot's own columns with the rest of ``x`` fixed."""
        return self.lu.solve(self.c - self.M @ x)


def neighbours(P: BlockProblem) -> dict[int, set[int]]:
    out: dict[int, set[int]] = {a: set() for a in range(P.robots)}
    for a, b in np.unique(P.row_ends, axis=0).tolist():
        if a != b:
            out[a].add(b)
            out[b].add(a)
    return out


def block_gauss_seidel(P: BlockProblem, x0: np.ndarray, order: Sequence[int], params: GsParams,
                       has_prior: frozenset[int]) -> GsResult:
    """Sweeps over ``order`` until the stopping rule holds. ``has_prior``: robots with a prior row,
    which may update before any neighbour has."""
    x = np.array(x0, dtype=float)
    nbrs = neighbours(P)
    cache: dict[tuple[int, frozenset[int]], _RobotSystem] = {}
    initialised: set[int] = set()
    records: list[SweepRecord] = []
    for sweep in range(1, params.max_sweeps + 1):
        base = x.copy() if params.update == "jacobi" else x
        commits: list[tuple[np.ndarray, np.ndarray]] = []
        rec = SweepRecord([], {a: float("inf") for a in order}, {})
        start_init = set(initialised)
        for a in order:
            seen = start_init if params.update == "jacobi" else initialised
            usable = frozenset(nbrs[a] & seen) if params.flagged_init else frozenset(nbrs[a])
            if params.flagged_init and not usable and a not in has_prior:
                continue
            key = (a, usable)
            if key not in cache:
                cache[key] = _RobotSystem(P, a, usable)
            sysa = cache[key]
            old = x[sysa.cols]
            new = (1.0 - params.gamma) * old + params.gamma * sysa.solve(base)
            rec.change[a] = float(np.linalg.norm(new - old))
            rec.nnz[a] = sysa.nnz
            rec.updated.append(a)
            if params.update == "jacobi":
                commits.append((sysa.cols, new))
            else:
                x[sysa.cols] = new
            initialised.add(a)
        for cols, new in commits:
            x[cols] = new
        records.append(rec)
        if sweep > 1 and all(c <= params.eta for c in rec.change.values()):
            return GsResult(x, sweep, True, records)
    return GsResult(x, params.max_sweeps, False, records)


def direct_solve(P: BlockProblem) -> np.ndarray:
    """The centralized least-squares solution (one sparse factorisation)."""
    N = (P.A.T @ P.A).tocsc()
    return np.asarray(spla.splu(N).solve(np.asarray(P.A.T @ P.B)))
