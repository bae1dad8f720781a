"""Local components and their coordinates: patches (2018 paper Definition 2) and LMCCs.

A :class:`Component` is a set of nodes with coordinates in its own frame (arbitrary up to
a rigid motion and a reflection) plus the node pairs whose difference vectors it offers to
the stitching step, and a weight. A patch offers its centre-spoke pairs (eq. 4); an LMCC
offers every measured pair inside it (eq. 5/9).

Local coordinates: complete the local distance matrix (``mds.complete_local``), classical
MDS, then SMACOF on the measured pairs only (BASELINES.md 3.1: 50 iterations, 1e-7).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from uavrel.formation.mds import classical_mds_many, complete_local_many
from uavrel.formation.rangegraph import RangeGraph
from uavrel.formation.stress import smacof, smacof_batch


@dataclass(frozen=True)
class Component:
    nodes: np.ndarray        # (k,) node indices of the range graph
    coords: np.ndarray       # (k, 3) local coordinates, metres
    pairs: np.ndarray        # (p, 2) local row indices into nodes/coords: stitched pairs
    weight: float = 1.0
    kind: str = "patch"      # "patch" or "lmcc"
    ratio: float = 0.0       # redundant ratio (Definition 9) for LMCCs


def local_coordinates(g: RangeGraph, nodes: np.ndarray, smacof_iters: int = 50,
                      smacof_tol: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """Local 3-D coordinates of ``nodes`` from their mutual measured ranges.

    Returns (coords (k, 3), local measured edges (e, 2)).
    """
    X, sub = mds_start(g, nodes)
    X, _ = smacof(X, sub.edges, sub.d_m, max_iter=smacof_iters, rel_tol=smacof_tol)
    return X, sub.edges


def mds_start(g: RangeGraph, nodes: np.ndarray) -> tuple[np.ndarray, RangeGraph]:
    """Classical MDS of the completed local distance matrix: (coords (k, 3), local graph)."""
    (X, edges, d), = mds_starts(g, [np.asarray(nodes, dtype=int)])
    return X, RangeGraph(len(nodes), edges, d)


def _dense(g: RangeGraph) -> tuple[np.ndarray, np.ndarray]:
    """(n x n measured ranges, 0 elsewhere; n x n measured mask) of ``g``."""
    D = np.zeros((g.n, g.n))
    K = np.zeros((g.n, g.n), dtype=bool)
    if g.m:
        a, b = g.edges[:, 0], g.edges[:, 1]
        D[a, b] = D[b, a] = g.d_m
        K[a, b] = K[b, a] = True
    return D, K


@lru_cache(maxsize=64)
def _triu(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices i < j of a k x k matrix, row-major (read-only, shared)."""
    iu, ju = np.triu_indices(k, 1)
    iu.flags.writeable = ju.flags.writeable = False
    return iu, ju


def _local_edges(K: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """The measured pairs of ``nodes`` as ``g.induced(nodes).edges``: local i < j in the
    order of ``nodes``, lexicographically sorted."""
    iu, ju = _triu(len(nodes))
    sel = K[nodes[iu], nodes[ju]]
    return np.stack([iu[sel], ju[sel]], axis=1).reshape(-1, 2)


def mds_starts(g: RangeGraph, node_sets: list[np.ndarray],
               dense: tuple[np.ndarray, np.ndarray] | None = None
               ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """:func:`mds_start` of many node sets: [(coords (k, 3), local edges (e, 2), ranges (e,))].

    The local distance matrices are read out of one dense n x n matrix of the graph
    (``dense``, from ``_dense(g)`` if not given), and the sets of one size are completed and
    embedded as one stack (``mds.complete_local_many``, ``mds.classical_mds_many``). The
    local edges are those of ``g.induced(nodes)``."""
    Dg, Kg = _dense(g) if dense is None else dense
    out: list = [None] * len(node_sets)
    by_size: dict[int, list[int]] = {}
    for r, nodes in enumerate(node_sets):
        by_size.setdefault(len(nodes), []).append(r)
    for k, rs in by_size.items():
        idx = np.array([np.asarray(node_sets[r], dtype=int) for r in rs]).reshape(len(rs), k)
        D = Dg[idx[:, :, None], idx[:, None, :]]
        known = Kg[idx[:, :, None], idx[:, None, :]]
        X = classical_mds_many(complete_local_many(D, known), 3)
        for q, r in enumerate(rs):
            e = _local_edges(Kg, idx[q])
            out[r] = (X[q], e, D[q, e[:, 0], e[:, 1]])
    return out


def local_coordinates_many(g: RangeGraph, node_sets: list[np.ndarray], smacof_iters: int = 50,
                           smacof_tol: float = 1e-7) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`local_coordinates` for many components, with one batched SMACOF
    (``stress.smacof_batch``): same starts, same iteration and stop rule.

    On a complete graph (every pair measured: the first slots of the expanding swarm) every
    patch {i} + N(i) and every LMCC is the whole vertex set, listed in another node order:
    one fitting problem, whose completed distance matrix is the same matrix with its rows
    and columns permuted, and classical MDS and SMACOF are equivariant under that
    permutation (up to the local frame's O(3) gauge, which the stitching fits per component
    anyway). There the set is fitted once, in the order of its first occurrence, and the
    other components take its rows in their own order (their local edges are their own);
    the stitched result then differs from fitting each copy by round-off only (per-slot errors
    within 1e-11 m on the tracking benchmark). On other graphs every set is fitted as
    listed, even where two components share a set: the stitching of a sparse graph
    (ARAP's AAAP start and alternation on a floppy static topology) does not damp
    round-off, and a copy fitted in another order moved its result by up to 93 m there."""
    sets = [np.asarray(nodes, dtype=int) for nodes in node_sets]
    dense = _dense(g)
    if g.n >= 2 and g.m == g.n * (g.n - 1) // 2:
        first: dict[bytes, int] = {}
        rep = [first.setdefault(np.sort(s).tobytes(), r) for r, s in enumerate(sets)]
    else:
        rep = list(range(len(sets)))
    uniq = [r for r in range(len(sets)) if rep[r] == r]
    starts = mds_starts(g, [sets[r] for r in uniq], dense)
    X = smacof_batch([x for x, _, _ in starts], [e for _, e, _ in starts],
                     [d for _, _, d in starts], smacof_iters, smacof_tol)
    fitted = {r: (x, e) for r, x, (_, e, _) in zip(uniq, X, starts)}
    out = []
    for r, s in enumerate(sets):
        if rep[r] == r:
            out.append(fitted[r])
            continue
        base_nodes = sets[rep[r]]
        where = np.empty(dense[0].shape[0], dtype=int)
        where[base_nodes] = np.arange(len(base_nodes))
        out.append((fitted[rep[r]][0][where[s]], _local_edges(dense[1], s)))
    return out


def patch_node_sets(g: RangeGraph, min_degree: int = 3) -> list[np.ndarray]:
    """[i] + sorted N(i) for every node with at least ``min_degree`` neighbours."""
    return [np.array([i] + sorted(g.adjacency[i]), dtype=int)
            for i in range(g.n) if len(g.adjacency[i]) >= min_degree]


def patches_from(node_sets: list[np.ndarray], coords: list[np.ndarray]) -> list[Component]:
    out = []
    for nodes, X in zip(node_sets, coords):
        d = len(nodes) - 1
        pairs = np.stack([np.zeros(d, dtype=int), np.arange(1, d + 1)], axis=1)
        out.append(Component(nodes, X, pairs, 1.0, "patch"))
    return out


def build_patches(g: RangeGraph, min_degree: int = 3, smacof_iters: int = 50,
                  smacof_tol: float = 1e-7) -> list[Component]:
    """One patch per node with at least ``min_degree`` neighbours (BASELINES.md 3.5: d = 3)."""
    sets = patch_node_sets(g, min_degree)
    local = local_coordinates_many(g, sets, smacof_iters, smacof_tol)
    return patches_from(sets, [x for x, _ in local])
