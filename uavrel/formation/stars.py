"""2-4-star detection (2018 paper Algorithm 1, Theorems 1-2).

A 2-star has two adjacent centres joined to every other vertex (Definition 6). By
Theorem 1 it is generically globally rigid in R^3 iff it is 4-vertex-connected, and by
Theorem 2 (with k = 2, L = 4) that holds when the non-centre part is 2-connected. So, per
edge (i, j): take the common neighbours C, split G[C] into its biconnected components
(networkx, Hopcroft-Tarjan), and each block B gives the 2-4-star G[{i, j} | B].

Pitfall (BASELINES.md 6.2): networkx returns a bridge as a 2-vertex block. K2 is not
2-connected in the sense Theorem 2 needs (a 4-connected graph has at least 5 vertices),
so blocks with fewer than 3 vertices are dropped: {i, j} plus a dyad is a K4, globally
rigid but only 3-connected, and not a 2-4-star. Identical vertex sets found from
different centre edges are reported once.
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx

from uavrel.formation.rangegraph import RangeGraph


@dataclass(frozen=True)
class Star:
    centres: tuple[int, int]
    nodes: frozenset[int]


def common_neighbour_blocks(adj: list[set[int]] | nx.Graph, i: int, j: int) -> list[frozenset[int]]:
    """Biconnected blocks (>= 3 vertices) of the subgraph induced by N(i) & N(j)."""
    nb = (lambda u: set(adj[u])) if isinstance(adj, nx.Graph) else (lambda u: adj[u])
    common = nb(i) & nb(j)
    k = len(common)
    if k < 3:
        return []
    inner = {u: nb(u) & common for u in common}
    if 2 * min(len(v) for v in inner.values()) >= k:
        # fast path: minimum degree >= k/2 (k >= 3) makes G[C] Hamiltonian (Dirac's theorem),
        # hence 2-connected: one block, no graph library call (includes the complete case)
        return [frozenset(common)]
    h = nx.Graph()
    h.add_nodes_from(common)
    h.add_edges_from((u, v) for u, vs in inner.items() for v in vs if u < v)
    return [frozenset(b) for b in nx.biconnected_components(h) if len(b) >= 3]


def detect_stars(graph: RangeGraph | nx.Graph) -> list[Star]:
    """All distinct 2-4-stars of the graph (Algorithm 1), in a deterministic order."""
    if isinstance(graph, RangeGraph):
        adj, edges = graph.adjacency, graph.edges.tolist()
    else:
        adj = graph
        edges = sorted((min(u, v), max(u, v)) for u, v in graph.edges())
    seen: set[frozenset[int]] = set()
    out: list[Star] = []
    for i, j in edges:
        for block in sorted(common_neighbour_blocks(adj, i, j), key=sorted):
            nodes = frozenset(block | {i, j})
            if nodes not in seen:
                seen.add(nodes)
                out.append(Star((i, j), nodes))
    return out
