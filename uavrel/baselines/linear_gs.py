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

#: Added to the diagonal of a robot's normal matrix only if it does not factor: a block with a
#: direction no kept row reaches (possible only with flagged initialisation). Not added to every
#: block, because on an ill-conditioned stage it moves the fixed point by RIDGE / (smallest
#: eigenvalue): 1e-5 relative on parking-garage's pose stage, whose eigenvalues go down to ~1e-7.
RIDGE = 1e-12


@dataclass(frozen=True)
class GsParams:
    """One stage's settings (BASELINES.md section 8 defaults)."""

    eta: float = 0.1
    max_sweeps: int = 1000
    gamma: float = 1.0                 # relaxation: 1 is Gauss--Seidel, otherwise SOR / JOR
    update: str = "gs"                 # "gs" (commit at once, incUpdate) | "jacobi" (postUpdate)
    flagged_init: bool = True
    fast_forward: bool = False         # the stationary sweeps by powers of their map (GS, gamma 1)

    def __post_init__(self) -> None:
        if self.update not in ("gs", "jacobi"):
            raise ValueError(f"unknown update {self.update!r}; expected gs or jacobi")
        bad = [f"{name} {val!r} ({rule})" for name, val, ok, rule in (
            ("eta", self.eta, self.eta >= 0, "need >= 0"),
            ("max_sweeps", self.max_sweeps, self.max_sweeps >= 1, "need >= 1"),
            ("gamma", self.gamma, self.gamma > 0, "need > 0"),
            ("fast_forward", self.fast_forward, not self.fast_forward or (self.update == "gs" and self.gamma == 1.0),
             "needs Gauss-Seidel with relaxation 1")) if not ok]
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
    """One sweep, or ``repeat`` sweeps alike: who updated, the change of each robot (inf if it
    skipped, nan in fast-forwarded sweeps), their normal matrices' nonzeros (what a robot's solve
    costs)."""

    updated: list[int]
    change: dict[int, float]
    nnz: dict[int, int]
    repeat: int = 1                    # sweeps alike (fast-forwarded ones; their change is not kept)


@dataclass
class GsResult:
    x: np.ndarray
    sweeps: int
    converged: bool
    records: list[SweepRecord] = field(default_factory=list)
    #: fast-forward only: the explicit sweeps' change stayed above eta at the rounding level of a
    #: sweep (:data:`FLOOR_MISSES` sweeps in a row after the exact change fell below it), so the
    #: rest of the run went to the cap (and its last, explicit sweep decides ``converged``). The
    #: explicit sweeps there stop, if ever, only where rounding lets them (a bitwise fixed point,
    #: change 0), which no fast-forward can foresee.
    at_floor: bool = False


#: Explicit sweeps in a row that do not stop where the fast-forward's exact change says they would
#: before the rest of the run is taken to stop only at the cap (the change is rounding there).
#: Not a handful: where the change falls by 1e-4 of itself per sweep and the rounding of
#: ``new - old`` is as large (sphere2500's pose stage at eta 1e-9), the explicit stop comes a few
#: sweeps after the exact one.
FLOOR_MISSES = 50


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
        try:
            self.lu = spla.splu(N)
            self.N = N
        except RuntimeError:                   # exactly singular
            self.N = (N + RIDGE * sp.identity(N.shape[0], format="csc")).tocsc()
            self.lu = spla.splu(self.N)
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
    which may update before any neighbour has. With ``params.fast_forward`` the stationary sweeps
    are computed by powers of their map (:class:`StationaryMap`) and end in the same state."""
    x = np.array(x0, dtype=float)
    nbrs = neighbours(P)
    cache: dict[tuple[int, frozenset[int]], _RobotSystem] = {}
    initialised: set[int] = set()
    records: list[SweepRecord] = []
    forward = params.fast_forward
    ff: StationaryMap | None = None
    stop_at, floored = 0, False                      # the sweep the fast-forward expects to stop
    sweep = 0
    while sweep < params.max_sweeps:
        sweep += 1
        before = set(initialised)
        prev = x.copy() if forward else x
        base = x.copy() if params.update == "jacobi" else x
        commits: list[tuple[np.ndarray, np.ndarray]] = []
        rec = SweepRecord([], {a: float("inf") for a in order}, {})
        systems: list[_RobotSystem] = []
        for a in order:
            seen = before if params.update == "jacobi" else initialised
            usable = frozenset(nbrs[a] & seen) if params.flagged_init else frozenset(nbrs[a])
            if params.flagged_init and not usable and a not in has_prior:
                continue
            key = (a, usable)
            if key not in cache:
                cache[key] = _RobotSystem(P, a, usable)
            sysa = cache[key]
            systems.append(sysa)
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
            return GsResult(x, sweep, True, records, at_floor=floored)
        if forward and sweep > 1 and initialised == before and systems:
            # every later sweep repeats this one's systems: jump to the last sweep before the stop,
            # or, once the explicit sweeps have missed the expected stop FLOOR_MISSES times, to the cap
            floored = floored or (bool(stop_at) and sweep >= stop_at + FLOOR_MISSES - 1)
            if ff is None or floored:
                ff = ff or StationaryMap(P, systems)
                jump, x, ahead = ff.jump(x, prev, rec, params.eta, params.max_sweeps - sweep, floor=floored)
                if jump:
                    records.append(SweepRecord(list(rec.updated), {a: float("nan") for a in order},
                                               dict(rec.nnz), repeat=jump))
                sweep += jump
                stop_at = sweep + ahead if ahead and not floored else 0
    return GsResult(x, params.max_sweeps, False, records, at_floor=floored)


class StationaryMap:
    """The Gauss--Seidel sweep, once no robot's kept rows change, as a linear map of the separator
    values' error, and its powers: ``k`` sweeps in ``log2 k`` matrix squarings.

    In one sweep robot ``a`` reads the columns of robots before it in the order at their values of
    this sweep and those of robots after it at the last sweep's; only the latter (``S``) carry
    state from sweep to sweep. So with ``x*`` the sweep's fixed point (every robot's normal
    equations at once, one sparse factorisation) the error after a sweep is ``F e_S``, ``F`` being
    one sweep without right-hand side applied to the identity on ``S``; on ``S`` it is
    ``F_S e_S``, and so is the change ``d_S = x_S - x_S_prev``. Robot ``a``'s change in the next
    sweep is ``|(F d_S)_a|``, the quantity the stopping rule tests. Carrying the error, not the
    state, keeps the powers' rounding off the fixed point, which a slow sweep (``F_S``'s largest
    eigenvalue within 1e-9 of 1 on parking-garage's pose stage) would amplify.

    :meth:`jump` finds the last sweep before the stop by doubling then bisection over the powers.
    That assumes the stopping test, once met, stays met: true of the geometric tail these long
    runs are in, not a theorem. The sweeps after the jump are explicit, so the stop itself is
    decided by real sweeps. Memory: ``F`` (columns x ``|S|``) and one ``|S| x |S|`` matrix per
    doubling (about 160 MB each on parking-garage's pose stage, ``|S|`` = 4488).
    """

    def __init__(self, P: BlockProblem, systems: list[_RobotSystem]) -> None:
        self.systems = systems
        cols = P.A.shape[1]
        pos = np.full(cols, -1)                      # position in the sweep of each column's robot
        for p, sy in enumerate(systems):
            pos[sy.cols] = p
        later = [np.unique(sy.M.indices) for sy in systems]
        later = [r[pos[r] > p] for p, r in enumerate(later)]
        self.S = np.unique(np.concatenate(later)) if later else np.zeros(0, dtype=np.int64)
        self.updated = np.concatenate([sy.cols for sy in systems])
        self.row_of = np.full(cols, -1)
        self.row_of[self.updated] = np.arange(len(self.updated))
        self.rows_S = self.row_of[self.S]            # S's rows in F and x*
        E = np.zeros((cols, len(self.S)))
        E[self.S, np.arange(len(self.S))] = 1.0
        for sy in systems:                           # one sweep, no right-hand side
            E[sy.cols] = sy.lu.solve(np.asarray(-(sy.M @ E)))
        self.F = E[self.updated]
        self.F_S = self.F[self.rows_S]
        self.blocks = [self.row_of[sy.cols] for sy in systems]
        self.k = P.B.shape[1]

    @classmethod
    def every_row(cls, P: BlockProblem, order: Sequence[int]) -> "StationaryMap":
        """The map of the sweep in which every robot of ``order`` uses all its rows (where a run
        ends up once every robot has updated)."""
        nbrs = neighbours(P)
        return cls(P, [_RobotSystem(P, a, frozenset(nbrs[a])) for a in order])

    def fixed_point(self, x: np.ndarray) -> np.ndarray:
        """The updated columns' values that a sweep leaves unchanged (the others held at ``x``):
        ``N_aa x_a + M_a x = c_a`` (``N_aa`` as the robot factored it) for every robot at once, one
        sparse factorisation."""
        U = self.updated
        held = np.ones(len(x), dtype=bool)
        held[U] = False
        rows = []
        for sy, b in zip(self.systems, self.blocks):          # a robot's rows: its own block, then M_a
            own = sy.N.tocoo()
            rows.append(sp.csr_matrix((own.data, (own.row, own.col + b[0])), shape=(len(b), len(U)))
                        + sy.M[:, U])
        rhs = np.vstack([np.asarray(sy.c - sy.M[:, held] @ x[held]) for sy in self.systems])
        return np.asarray(spla.splu(sp.vstack(rows).tocsc()).solve(rhs))

    def stops(self, d_S: np.ndarray, eta: float, never: bool = False) -> bool:
        """Whether the sweep after a change ``d_S`` of the separator values meets ``eta``."""
        if never:
            return False
        d = self.F @ d_S
        return all(float(np.linalg.norm(d[b])) <= eta for b in self.blocks)

    def jump(self, x: np.ndarray, prev: np.ndarray, rec: SweepRecord, eta: float, budget: int,
             floor: bool = False) -> tuple[int, np.ndarray, int]:
        """From ``x`` (after a stationary sweep) and ``prev`` (before it): how many sweeps, at most
        ``budget - 1``, to advance so that the next sweep still does not stop, the state then, and
        after how many more sweeps the stop is due (0: never). ``floor``: take the rule never to
        hold (the explicit sweeps' change is rounding above eta) and go to the cap."""
        # a robot that skips every sweep (inf) keeps the rule from ever holding
        never = floor or any(c == float("inf") for c in rec.change.values())
        k = self.k
        d_S = x[self.S] - prev[self.S]
        if budget <= 1:
            return 0, x, 0
        if self.stops(d_S, eta, never):
            return 0, x, 1
        star = self.fixed_point(x)
        W = np.hstack([x[self.S] - star[self.rows_S], d_S])     # error and change on S
        powers = [self.F_S]                          # F_S^(2^j)
        while 2 ** len(powers) < budget and not self.stops(powers[-1] @ W[:, k:], eta, never):
            powers.append(powers[-1] @ powers[-1])
        done = 0
        for j in range(len(powers) - 1, -1, -1):
            if done + 2 ** j > budget - 1:
                continue
            nxt = powers[j] @ W
            if not self.stops(nxt[:, k:], eta, never):
                W, done = nxt, done + 2 ** j
        if not done:
            return 0, x, 0 if never else 2
        out = x.copy()
        # the state is x* + F e_prev, e_prev = e - d being the separators' error one sweep before
        out[self.updated] = star + self.F @ (W[:, :k] - W[:, k:])
        return done, out, 0 if never else 2


def direct_solve(P: BlockProblem) -> np.ndarray:
    """The centralized least-squares solution (one sparse factorisation)."""
    N = (P.A.T @ P.A).tocsc()
    return np.asarray(spla.splu(N).solve(np.asarray(P.A.T @ P.B)))
