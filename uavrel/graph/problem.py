"""A least-squares problem over UAV poses, and its compiled, solve-ready form.

:class:`Problem` is the frozen description (which poses are free, which are held fixed,
which measurements tie them, which poses get a prior). :func:`compile_problem` turns it
into index arrays and stacked measurement data ONCE, so that a distributed scheme can
re-solve the same local graph many times with new neighbour states (the fixed poses) or
new prior means without paying the set-up again.

Normal-equation layout: every factor of a type contributes a ``(6a x 6a)`` block (a = number
of ends) that is scattered into ``J^T W J`` by a single ``np.bincount`` over precomputed
target indices; ends that are fixed point at a trash bin. Small problems (``dof <=
dense_max_dof``) assemble a dense matrix (solved by a dense Cholesky); large ones assemble
the data array of a CSC matrix whose sparsity pattern is computed here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from uavrel.camera import Camera
from uavrel.graph import factors as F
from uavrel.graph.measurements import MeasurementSet, PosePrior, PositionPrior
from uavrel.lie import Pose
from uavrel.workmeter import charge

#: Largest number of degrees of freedom solved with dense linear algebra (see tools/bench_solver.py).
DENSE_MAX_DOF = 300

ROBUST_LOSSES = (None, "huber", "cauchy")
RELATIVE_POSE_COSTS = ("geodesic", "chordal")


@dataclass(frozen=True)
class Problem:
    """Frozen description of a pose-graph problem.

    ``free``: ids of variable poses, in the order of the tangent vector; ``fixed``: ids held
    constant (the root, or the neighbours of an NBM local graph); every edge's ends must be in
    ``free | fixed``. ``prior_ids``: free ids anchored by a :class:`PosePrior` whose mean and
    sigmas are given at solve time. ``robust``: loss on each measurement factor's whitened
    norm (priors are never robustified: they are anchors the algorithm chooses).
    ``relative_poses``: g2o-style edges (benchmarks), costed ``relative_pose_cost``.
    ``positions``: measured positions of poses (GNSS fixes; unary, robustified like the
    measurements, since they are measurements).
    """

    free: tuple[int, ...]
    fixed: frozenset[int]
    measurements: MeasurementSet
    camera: Camera
    prior_ids: tuple[int, ...] = ()
    robust: str | None = None
    robust_k: float = 1.345
    relative_poses: tuple[F.RelativePose, ...] = ()
    relative_pose_cost: str = "geodesic"
    detection_z_min_m: float = F.Z_MIN_M
    positions: tuple[PositionPrior, ...] = ()

    def __post_init__(self) -> None:
        free = tuple(int(i) for i in self.free)
        object.__setattr__(self, "free", free)
        object.__setattr__(self, "fixed", frozenset(int(i) for i in self.fixed))
        object.__setattr__(self, "prior_ids", tuple(int(i) for i in self.prior_ids))
        if len(set(free)) != len(free):
            raise ValueError(f"free ids repeat: {free}")
        both = set(free) & self.fixed
        if both:
            raise ValueError(f"ids both free and fixed: {sorted(both)}")
        known = set(free) | self.fixed
        ms = self.measurements
        for kind, edges in (
            ("range", ms.ranges), ("detection", ms.detections), ("common_view", ms.common_views),
            ("relative_pose", self.relative_poses),
        ):
            for e in edges:
                if e.i not in known or e.j not in known:
                    raise ValueError(f"{kind} edge ({e.i}, {e.j}) has an end outside free | fixed")
                if e.i == e.j:
                    raise ValueError(f"{kind} edge ({e.i}, {e.j}) joins a pose to itself")
        for q in self.positions:
            if q.i not in known:
                raise ValueError(f"position prior on {q.i}, outside free | fixed")
        bad = [i for i in self.prior_ids if i not in set(free)]
        if bad or len(set(self.prior_ids)) != len(self.prior_ids):
            raise ValueError(f"prior_ids must be distinct free ids; bad: {bad or list(self.prior_ids)}")
        if self.robust not in ROBUST_LOSSES:
            raise ValueError(f"robust must be one of {ROBUST_LOSSES}, got {self.robust!r}")
        if not self.robust_k > 0:
            raise ValueError(f"robust_k must be > 0, got {self.robust_k}")
        if self.relative_pose_cost not in RELATIVE_POSE_COSTS:
            raise ValueError(f"relative_pose_cost must be one of {RELATIVE_POSE_COSTS}")


@dataclass
class Block:
    """All factors of one type, with their ends as node indices and assembly targets."""

    name: str
    fn: Callable
    data: object
    ia: np.ndarray                  # (m,) node index of end i
    ib: np.ndarray | None           # (m,) node index of end j, None for unary factors
    k: int                          # residual dimension
    robust: bool                    # robust loss applies
    h_tgt: np.ndarray = field(default=None)   # (m * (6a)^2,) flat targets in H (trash = last bin)
    g_tgt: np.ndarray = field(default=None)   # (m * 6a,) targets in g
    cols: np.ndarray = field(default=None)    # (m, 6a) tangent column per local coordinate, -1 if fixed

    @property
    def m(self) -> int:
        return len(self.ia)


@dataclass
class CompiledProblem:
    """Index arrays and measurement data of a :class:`Problem`, built once (see module doc)."""

    problem: Problem
    ids: tuple[int, ...]            # free ids then fixed ids (sorted); node index = position
    n_free: int
    blocks: list[Block]             # measurement blocks, in residual order
    prior_block: Block | None       # data filled per solve
    dense: bool
    h_size: int                     # dense: D*D; sparse: nnz
    csc_indices: np.ndarray | None = None
    csc_indptr: np.ndarray | None = None
    diag_pos: np.ndarray | None = None   # positions of the diagonal in the H data array
    _targets: dict = field(default_factory=dict)   # concatenated assembly targets, by block count

    @property
    def dof(self) -> int:
        return 6 * self.n_free

    # -- states -------------------------------------------------------------------------
    def gather(self, states: Mapping[int, Pose]) -> tuple[np.ndarray, np.ndarray]:
        """Stacked (N,3,3) rotations and (N,3) translations of every node, free first."""
        try:
            poses = [states[i] for i in self.ids]
        except KeyError as exc:
            raise ValueError(f"no state given for UAV {exc.args[0]}") from None
        if not poses:
            return np.zeros((0, 3, 3)), np.zeros((0, 3))
        return np.array([p.R for p in poses], float), np.array([p.t for p in poses], float)

    def scatter(self, R: np.ndarray, t: np.ndarray) -> dict[int, Pose]:
        """Free states back to a dict {id: Pose}."""
        return {i: Pose(R[k].copy(), t[k].copy()) for k, i in enumerate(self.ids[: self.n_free])}

    def with_priors(self, priors: Sequence[PosePrior]) -> list[Block]:
        """The blocks to evaluate, with the prior block's data set from ``priors``."""
        want = self.problem.prior_ids
        if self.prior_block is None:
            if priors:
                raise ValueError("priors given but the problem declares no prior_ids")
            return self.blocks
        by_id = {p.i: p for p in priors}
        if len(by_id) != len(priors) or set(by_id) != set(want):
            raise ValueError(f"need exactly one prior for each of prior_ids {want}, got {[p.i for p in priors]}")
        return self.blocks + [replace(self.prior_block, data=F.PriorData.from_records([by_id[i] for i in want]))]

    # -- evaluation ---------------------------------------------------------------------
    def evaluate(self, blocks: list[Block], R: np.ndarray, t: np.ndarray, jac: bool):
        """Per block (r (m,k), J (m,k,6a) or None)."""
        charge("eval")
        charge("eval_block", len(blocks))
        charge("eval_factor", sum(b.m for b in blocks))
        out = []
        for b in blocks:
            if b.ib is None:
                r, J = b.fn(R[b.ia], t[b.ia], b.data, jac)
            else:
                r, Ja, Jb = b.fn(R[b.ia], t[b.ia], R[b.ib], t[b.ib], b.data, jac)
                J = np.concatenate([Ja, Jb], axis=2) if jac else None
            out.append((r, J))
        return out

    def assemble(self, blocks: list[Block], evals, weights: list[np.ndarray | None]):
        """H = J^T W J (dense array or CSC data vector) and g = J^T W r."""
        charge("assemble")
        charge("assemble_factor", sum(b.m for b in blocks))
        hv, gv = [], []
        for (r, J), w in zip(evals, weights):
            Jw = J if w is None else J * w[:, None, None]
            JwT = np.swapaxes(Jw, 1, 2)
            hv.append((JwT @ J).ravel())
            gv.append((JwT @ r[:, :, None]).ravel())
        D = self.dof
        if hv:
            key = len(blocks)                       # blocks is self.blocks, optionally + the prior block
            if key not in self._targets:
                self._targets[key] = (np.concatenate([b.h_tgt for b in blocks]),
                                      np.concatenate([b.g_tgt for b in blocks]))
            ht, gt = self._targets[key]
            h = np.bincount(ht, np.concatenate(hv), minlength=self.h_size + 1)[: self.h_size]
            g = np.bincount(gt, np.concatenate(gv), minlength=D + 1)[:D]
        else:
            h, g = np.zeros(self.h_size), np.zeros(D)
        if self.dense:
            h = h.reshape(D, D)
        return h, g

    def h_matrix(self, h: np.ndarray):
        """The assembled H as a dense array or a CSC matrix."""
        if self.dense:
            return h
        return sp.csc_matrix((h, self.csc_indices, self.csc_indptr), shape=(self.dof, self.dof))


def _block_columns(ia: np.ndarray, ib: np.ndarray | None, n_free: int) -> np.ndarray:
    """(m, 6a) tangent column of each local Jacobian column, -1 where the end is fixed."""
    ends = [ia] if ib is None else [ia, ib]
    cols = []
    for e in ends:
        c = 6 * e[:, None] + np.arange(6)[None, :]
        cols.append(np.where((e < n_free)[:, None], c, -1))
    return np.concatenate(cols, axis=1)


def compile_problem(p: Problem, dense_max_dof: int = DENSE_MAX_DOF) -> CompiledProblem:
    """Build every index array and data array of ``p`` once (see the module doc)."""
    fixed_sorted = tuple(sorted(p.fixed))
    ids = p.free + fixed_sorted
    index = {i: k for k, i in enumerate(ids)}
    n_free = len(p.free)
    ms = p.measurements
    robust = p.robust is not None

    def ends(edges) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([index[e.i] for e in edges], dtype=np.int64),
                np.array([index[e.j] for e in edges], dtype=np.int64))

    blocks: list[Block] = []
    if ms.ranges:
        blocks.append(Block("range", F.range_residual, F.RangeData.from_records(ms.ranges), *ends(ms.ranges), 1, robust))
    if ms.detections:
        data = F.DetectionData.from_records(ms.detections, p.camera, p.detection_z_min_m)
        blocks.append(Block("detection", F.detection_residual, data, *ends(ms.detections), 2, robust))
    if ms.common_views:
        ia, ib = ends(ms.common_views)
        blocks.append(Block("cv_rotation", F.rotation_residual, F.RotationData.from_records(ms.common_views),
                            ia, ib, 3, robust))
        blocks.append(Block("cv_translation", F.translation_residual,
                            F.TranslationData.from_records(ms.common_views), ia, ib, 3, robust))
    if p.relative_poses:
        edges = list(p.relative_poses)
        if p.relative_pose_cost == "chordal":
            blocks.append(Block("relpose_chordal", F.chordal_residual, F.ChordalData.from_records(edges),
                                *ends(edges), 12, robust))
        else:
            blocks.append(Block("relpose", F.relpose_residual, F.RelPoseData.from_records(edges),
                                *ends(edges), 6, robust))
    if p.positions:
        pos = list(p.positions)
        blocks.append(Block("position", F.position_residual, F.PositionData.from_records(pos),
                            np.array([index[q.i] for q in pos], dtype=np.int64), None, 3, robust))
    prior_block = None
    if p.prior_ids:
        prior_block = Block("prior", F.prior_residual, None,
                            np.array([index[i] for i in p.prior_ids], dtype=np.int64), None, 6, False)

    D = 6 * n_free
    dense = D <= dense_max_dof
    all_blocks = blocks + ([prior_block] if prior_block is not None else [])
    for b in all_blocks:
        b.cols = _block_columns(b.ia, b.ib, n_free)
    cp = CompiledProblem(p, ids, n_free, blocks, prior_block, dense, 0)
    charge("compile")
    charge("compile_factor", sum(b.m for b in all_blocks))
    if dense:
        cp.h_size = D * D
        for b in all_blocks:
            c = b.cols
            valid = (c[:, :, None] >= 0) & (c[:, None, :] >= 0)
            b.h_tgt = np.where(valid, c[:, :, None] * D + c[:, None, :], D * D).ravel()
            b.g_tgt = np.where(c >= 0, c, D).ravel()
    else:
        keys = []
        for b in all_blocks:
            c = b.cols
            valid = (c[:, :, None] >= 0) & (c[:, None, :] >= 0)
            # key = col * D + row (CSC order); element (p, q) of a block is H[c_p, c_q].
            keys.append(np.where(valid, c[:, None, :] * D + c[:, :, None], -1).ravel())
        allk = np.concatenate(keys) if keys else np.zeros(0, np.int64)
        diag = np.arange(D, dtype=np.int64) * (D + 1)
        uniq = np.unique(np.concatenate([allk[allk >= 0], diag]))
        nnz = len(uniq)
        cp.h_size = nnz
        cp.csc_indices = (uniq % D).astype(np.int32)
        cp.csc_indptr = np.concatenate([[0], np.cumsum(np.bincount(uniq // D, minlength=D))]).astype(np.int32)
        cp.diag_pos = np.searchsorted(uniq, diag)
        for b, kk in zip(all_blocks, keys):
            pos = np.searchsorted(uniq, kk)
            b.h_tgt = np.where(kk >= 0, pos, nnz)
            b.g_tgt = np.where(b.cols >= 0, b.cols, D).ravel()
    return cp
