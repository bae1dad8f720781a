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

import numpy as np

from uavrel.formation.mds import classical_mds, complete_local
from uavrel.formation.rangegraph import RangeGraph
from uavrel.formation.stress import smacof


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
    sub = g.induced(nodes)
    k = len(nodes)
    D = np.zeros((k, k))
    known = np.zeros((k, k), dtype=bool)
    if sub.m:
        a, b = sub.edges[:, 0], sub.edges[:, 1]
        D[a, b] = D[b, a] = sub.d_m
        known[a, b] = known[b, a] = True
    X = classical_mds(complete_local(D, known), 3)
    X, _ = smacof(X, sub.edges, sub.d_m, max_iter=smacof_iters, rel_tol=smacof_tol)
    return X, sub.edges


def build_patches(g: RangeGraph, min_degree: int = 3, smacof_iters: int = 50,
                  smacof_tol: float = 1e-7) -> list[Component]:
    """One patch per node with at least ``min_degree`` neighbours (BASELINES.md 3.5: d = 3)."""
    out: list[Component] = []
    for i in range(g.n):
        nbrs = sorted(g.adjacency[i])
        if len(nbrs) < min_degree:
            continue
        nodes = np.array([i] + nbrs, dtype=int)
        coords, _ = local_coordinates(g, nodes, smacof_iters, smacof_tol)
        pairs = np.stack([np.zeros(len(nbrs), dtype=int), np.arange(1, len(nbrs) + 1)], axis=1)
        out.append(Component(nodes, coords, pairs, 1.0, "patch"))
    return out
