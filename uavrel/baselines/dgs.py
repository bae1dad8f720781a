"""DGS: two-stage distributed Gauss--Seidel (Choudhary et al. 2017; BASELINES.md section 1).

Stage 1 estimates relaxed rotations by the chordal relaxation
``min sum w ||M_j - M_i R_ij||_F^2 + ||M_a - I||_F^2``; each ``M`` is then projected onto SO(3).
Stage 2 linearises the chordal pose cost once at those rotations with zero translations and
solves for ``delta = (theta, t)``; the estimate is ``R = R^ Exp(theta)``, ``t``. Both stages are
linear least squares solved by robot-block Gauss--Seidel (:mod:`~uavrel.baselines.linear_gs`);
their centralized solution (:func:`two_stage`, one sparse factorisation each) is the estimate DGS
approximates, and the one it equals when ``eta`` goes to 0.

Unknowns: stage 1 stores ``X_p = M_p^T`` (3 columns of one 3x3 block per pose), because the rows of
``M`` decouple (``row_k(M_i R) = row_k(M_i) R``): one matrix, three right-hand sides. Stage 2 has
six columns per pose, ``(theta, t)``. Rows are row-major ``vec`` of the 3x3 residuals.

Weights (``weights``): ``"unit"``, the reference runner's default (isotropic unit noise), or
``"information"``: ``kappa`` on the rotation rows and ``tau`` on the translation rows, the weights
of the SE-Sync objective the result is scored by. The second is our option, not the code's
``useBetweenNoise`` (which passes a variance as a sigma).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from uavrel.baselines.linear_gs import BlockProblem, GsParams, GsResult, block_gauss_seidel, direct_solve
from uavrel.baselines.posegraph import PoseGraph, Split
from uavrel.lie import hat, so3_exp

#: The generators [e_k]x of so(3).
_G = hat(np.eye(3))


@dataclass(frozen=True)
class DgsParams:
    """BASELINES.md section 8: eta_r = eta_p = 0.1, 1000 sweeps per stage, gamma 1, GS, flagged init."""

    rotation: GsParams = field(default_factory=GsParams)
    pose: GsParams = field(default_factory=GsParams)
    weights: str = "unit"              # "unit" | "information"

    def __post_init__(self) -> None:
        if self.weights not in ("unit", "information"):
            raise ValueError(f"unknown weights {self.weights!r}; expected unit or information")


@dataclass
class DgsResult:
    R: np.ndarray                      # (n, 3, 3)
    t: np.ndarray                      # (n, 3)
    rotation: GsResult | None          # None for the centralized two-stage solve
    pose: GsResult | None
    order: list[int]                   # the sweep order (robots)
    colours: dict[int, int]            # robot -> colour (robots of one colour update together)


def _weights(pg: PoseGraph, weights: str) -> tuple[np.ndarray, np.ndarray]:
    if weights == "unit":
        return np.ones(pg.m), np.ones(pg.m)
    return np.sqrt(pg.kappa), np.sqrt(pg.tau)


def _coo(rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, shape: tuple[int, int]) -> sp.csr_matrix:
    keep = vals != 0.0
    return sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=shape)


def rotation_problem(pg: PoseGraph, split: Split, weights: str = "unit", anchor: int = 0) -> BlockProblem:
    """Stage 1: rows ``w (X_j - R_ij^T X_i)`` per edge (3 each), then ``X_anchor = I``."""
    wR, _ = _weights(pg, weights)
    m, n = pg.m, pg.n
    e = np.arange(m)
    rows, cols, vals = [], [], []
    for a in range(3):                      # row 3e + a
        rows.append(3 * e + a); cols.append(3 * pg.j + a); vals.append(wR)
        for b in range(3):                  # -(R^T)_{ab} = -R_{ba}
            rows.append(3 * e + a); cols.append(3 * pg.i + b); vals.append(-wR * pg.R[:, b, a])
    pr = 3 * m + np.arange(3)
    rows.append(pr); cols.append(3 * anchor + np.arange(3)); vals.append(np.ones(3))
    A = _coo(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), (3 * m + 3, 3 * n))
    B = np.zeros((3 * m + 3, 3))
    B[3 * m:] = np.eye(3)
    ends = np.repeat(np.stack([split.owner[pg.i], split.owner[pg.j]], 1), 3, axis=0)
    ends = np.vstack([ends, np.full((3, 2), split.owner[anchor])])
    return BlockProblem(A, B, np.repeat(split.owner, 3), ends, split.robots)


def rotations_from(x: np.ndarray) -> np.ndarray:
    """Stage 1's solution (3n, 3) of blocks ``M^T``, each ``M`` projected onto SO(3)."""
    M = x.reshape(-1, 3, 3).transpose(0, 2, 1)
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    U[:, :, 2] *= d[:, None]
    return U @ Vt


def pose_problem(pg: PoseGraph, split: Split, Rhat: np.ndarray, weights: str = "unit",
                 anchor: int = 0) -> BlockProblem:
    """Stage 2: the chordal pose residuals linearised at ``(Rhat, t = 0)`` (12 rows per edge), then
    ``delta_anchor = 0`` (6 rows)."""
    wR, wt = _weights(pg, weights)
    m, n = pg.m, pg.n
    Ri, Rj = Rhat[pg.i], Rhat[pg.j]
    # d vec(Ri Exp(th) Z) / d th_k = vec(Ri G_k Z); d vec(Rj Exp(th)) / d th_k = vec(Rj G_k)
    Ji = _vec_jac(Ri, pg.R)
    Jj = -_vec_jac(Rj, np.broadcast_to(np.eye(3), (m, 3, 3)))
    Jt = np.einsum("mab,mbc->mac", Ri, hat(pg.t))                              # d e_t / d th_i
    e = np.arange(m)
    rows, cols, vals = [], [], []
    for r in range(9):
        for k in range(3):
            rows += [12 * e + r, 12 * e + r]
            cols += [6 * pg.i + k, 6 * pg.j + k]
            vals += [wR * Ji[:, r, k], wR * Jj[:, r, k]]
    for r in range(3):
        rows += [12 * e + 9 + r, 12 * e + 9 + r]
        cols += [6 * pg.j + 3 + r, 6 * pg.i + 3 + r]
        vals += [wt, -wt]
        for k in range(3):
            rows.append(12 * e + 9 + r); cols.append(6 * pg.i + k); vals.append(wt * Jt[:, r, k])
    pr = 12 * m + np.arange(6)
    rows.append(pr); cols.append(6 * anchor + np.arange(6)); vals.append(np.ones(6))
    A = _coo(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), (12 * m + 6, 6 * n))
    cR = (Ri @ pg.R - Rj).reshape(m, 9) * wR[:, None]
    ct = -np.einsum("mab,mb->ma", Ri, pg.t) * wt[:, None]
    B = np.zeros((12 * m + 6, 1))
    B[: 12 * m, 0] = -np.hstack([cR, ct]).reshape(-1)
    ends = np.repeat(np.stack([split.owner[pg.i], split.owner[pg.j]], 1), 12, axis=0)
    ends = np.vstack([ends, np.full((6, 2), split.owner[anchor])])
    return BlockProblem(A, B, np.repeat(split.owner, 6), ends, split.robots)


def _vec_jac(Rl: np.ndarray, Rr: np.ndarray) -> np.ndarray:
    """(m, 9, 3): column k is row-major vec(Rl G_k Rr)."""
    return np.einsum("mab,kbc,mcd->madk", Rl, _G, Rr).reshape(len(Rl), 9, 3)


def poses_from(Rhat: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stage 2's retraction: ``R = Rhat Exp(theta)``, ``t`` as solved."""
    d = x.reshape(-1, 6)
    return Rhat @ so3_exp(d[:, :3]), d[:, 3:].copy()


def robot_order(split: Split, nbrs: dict[int, set[int]], sep_count: dict[tuple[int, int], int]) -> list[int]:
    """``orderRobots`` of the reference code (BASELINES.md 1.4): robot 0 first; then, pass by pass,
    every robot with separator edges to the ordered ones, by decreasing count (ties by id);
    unconnected robots last."""
    order = [0]
    rest = set(range(1, split.robots))
    while rest:
        counts = {b: sum(sep_count.get((min(a, b), max(a, b)), 0) for a in order) for b in rest}
        cand = sorted((b for b, c in counts.items() if c > 0), key=lambda b: (-counts[b], b))
        if not cand:
            order += sorted(rest)
            break
        order += cand
        rest -= set(cand)
    return order


def colour_order(order: Sequence[int], nbrs: dict[int, set[int]]) -> tuple[list[int], dict[int, int]]:
    """Greedy colouring of the robot graph in ``order``; the sweep visits colour 0's robots, then
    colour 1's, ... (each in ``order``). Robots of one colour share no edge, so updating them
    together is the same sweep (multicolour GS, BASELINES.md 1.4; our suggestion, not the paper's)."""
    colour: dict[int, int] = {}
    for a in order:
        used = {colour[b] for b in nbrs[a] if b in colour}
        colour[a] = next(c for c in range(len(order) + 1) if c not in used)
    pos = {a: k for k, a in enumerate(order)}
    return sorted(order, key=lambda a: (colour[a], pos[a])), colour


def separator_counts(pg: PoseGraph, split: Split) -> dict[tuple[int, int], int]:
    oi, oj = split.owner[pg.i], split.owner[pg.j]
    sep = oi != oj
    out: dict[tuple[int, int], int] = {}
    for a, b in zip(np.minimum(oi, oj)[sep].tolist(), np.maximum(oi, oj)[sep].tolist()):
        out[(a, b)] = out.get((a, b), 0) + 1
    return out


def run_dgs(pg: PoseGraph, split: Split, params: DgsParams = DgsParams()) -> DgsResult:
    """Both stages by distributed Gauss--Seidel, the anchor being robot 0's first pose."""
    anchor = int(split.poses(0)[0])
    nbrs = split.neighbours(pg)
    order, colours = colour_order(robot_order(split, nbrs, separator_counts(pg, split)), nbrs)
    prior = frozenset({int(split.owner[anchor])})
    P1 = rotation_problem(pg, split, params.weights, anchor)
    x0 = np.tile(np.eye(3), (pg.n, 1))                # unused until a robot's first update
    r1 = block_gauss_seidel(P1, x0, order, params.rotation, prior)
    Rhat = rotations_from(r1.x)
    P2 = pose_problem(pg, split, Rhat, params.weights, anchor)
    r2 = block_gauss_seidel(P2, np.zeros((6 * pg.n, 1)), order, params.pose, prior)
    R, t = poses_from(Rhat, r2.x)
    return DgsResult(R, t, r1, r2, order, colours)


def two_stage(pg: PoseGraph, weights: str = "unit", anchor: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The centralized two-stage estimate (Carlone et al. 2015) that DGS approximates."""
    one = Split(np.zeros(pg.n, dtype=np.int64), 1)
    Rhat = rotations_from(direct_solve(rotation_problem(pg, one, weights, anchor)))
    return poses_from(Rhat, direct_solve(pose_problem(pg, one, Rhat, weights, anchor)))
