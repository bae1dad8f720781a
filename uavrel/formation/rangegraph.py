"""The measured range graph of one time slot: who ranged whom and the measured distances.

Nodes are 0..n-1 (array indices, not UAV ids; the caller keeps the mapping). Edges are
stored once per unordered pair with i < j, sorted, so every algorithm sees the same order.
Distances are metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import networkx as nx
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


@dataclass(frozen=True)
class RangeGraph:
    n: int
    edges: np.ndarray            # (m, 2) int, i < j, lexicographically sorted
    d_m: np.ndarray              # (m,) measured distance, metres

    @staticmethod
    def from_pairs(n: int, pairs: list[tuple[int, int, float]]) -> "RangeGraph":
        """Build from (i, j, d) triples; duplicates of a pair are averaged."""
        arr = np.asarray(pairs, dtype=float).reshape(-1, 3)
        i, j = arr[:, 0].astype(int), arr[:, 1].astype(int)
        keep = i != j
        lo, hi, d = np.minimum(i, j)[keep], np.maximum(i, j)[keep], arr[keep, 2]
        if len(d) == 0:
            return RangeGraph(n, np.zeros((0, 2), dtype=int), np.zeros(0))
        keys, inv, count = np.unique(np.stack([lo, hi], axis=1), axis=0, return_inverse=True,
                                     return_counts=True)
        inv = inv.ravel()
        if len(keys) == len(d):                      # no duplicates: the distances as given
            out = np.empty(len(d))
            out[inv] = d
        else:
            out = np.bincount(inv, weights=d, minlength=len(keys)) / count
        return RangeGraph(n, keys.astype(int), out)

    @property
    def m(self) -> int:
        return int(self.edges.shape[0])

    @cached_property
    def adjacency(self) -> list[set[int]]:
        adj: list[set[int]] = [set() for _ in range(self.n)]
        for i, j in self.edges.tolist():        # Python ints: no numpy scalar per edge
            adj[i].add(j)
            adj[j].add(i)
        return adj

    @cached_property
    def dist(self) -> dict[tuple[int, int], float]:
        """Measured distance keyed by (min, max) pair."""
        return {(i, j): d for (i, j), d in zip(self.edges.tolist(), self.d_m.tolist())}

    def d(self, i: int, j: int) -> float | None:
        return self.dist.get((i, j) if i < j else (j, i))

    @cached_property
    def nx_graph(self) -> nx.Graph:
        g = nx.Graph()
        g.add_nodes_from(range(self.n))
        g.add_edges_from(self.edges.tolist())
        return g

    def degree(self) -> np.ndarray:
        return np.array([len(a) for a in self.adjacency], dtype=int)

    def _component_lists(self) -> list[np.ndarray]:
        """Connected components as sorted node arrays, in order of their smallest node
        (scipy's labelling on the edge list: no graph object per call)."""
        if self.n == 0:
            return []
        adj = coo_matrix((np.ones(self.m), (self.edges[:, 0], self.edges[:, 1])), shape=(self.n, self.n))
        count, labels = connected_components(adj, directed=False)
        order = np.argsort(labels, kind="stable")              # nodes ascending within a label
        return [c.copy() for c in np.split(order, np.cumsum(np.bincount(labels, minlength=count))[:-1])]

    def largest_component(self) -> np.ndarray:
        """Sorted node indices of the largest connected component (ties: smallest node)."""
        if self.n == 0:
            return np.zeros(0, dtype=int)
        return max(self._component_lists(), key=lambda c: (len(c), -c[0]))

    def components(self, min_size: int = 1) -> list[np.ndarray]:
        """Connected components of at least ``min_size`` nodes, sorted node arrays, largest
        first (ties: smallest node)."""
        out = self._component_lists()
        return sorted((c for c in out if len(c) >= min_size), key=lambda c: (-len(c), c[0]))

    def induced(self, nodes: np.ndarray) -> "RangeGraph":
        """Subgraph on ``nodes`` (re-indexed 0..k-1 in the given order)."""
        nodes = np.asarray(nodes, dtype=int)
        index = -np.ones(self.n, dtype=int)
        index[nodes] = np.arange(len(nodes))
        a, b = index[self.edges[:, 0]], index[self.edges[:, 1]]
        keep = (a >= 0) & (b >= 0)
        e = np.stack([a[keep], b[keep]], axis=1)
        e.sort(axis=1)
        order = np.lexsort((e[:, 1], e[:, 0])) if len(e) else np.zeros(0, dtype=int)
        return RangeGraph(len(nodes), e[order].reshape(-1, 2), self.d_m[keep][order])


def measure_ranges(positions: np.ndarray, radius_m: float, sigma_m: float,
                   rng: np.random.Generator, min_range_m: float = 0.1) -> RangeGraph:
    """Unit-disk range graph: every pair closer than ``radius_m`` (true distance) is measured
    with additive N(0, sigma_m^2) noise, clipped below at ``min_range_m`` (a range is positive).

    The noise is drawn for every pair i < j in a fixed order, then masked, so the noise of a
    pair does not depend on which other pairs happen to be in range.
    """
    p = np.asarray(positions, dtype=float)
    n = len(p)
    iu, ju = np.triu_indices(n, 1)
    true = np.linalg.norm(p[iu] - p[ju], axis=1)
    noise = rng.normal(0.0, sigma_m, size=true.shape)
    keep = true < radius_m
    edges = np.stack([iu[keep], ju[keep]], axis=1)
    d = np.maximum(true[keep] + noise[keep], min_range_m)
    return RangeGraph(n, edges.reshape(-1, 2), d)
