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


def _two_connected(inner: dict[int, set[int]]) -> bool:
    """Exact test: the graph with adjacency ``inner`` (>= 3 vertices) is connected and has no
    articulation point, i.e. it is 2-connected (one block). One iterative Hopcroft-Tarjan
    lowpoint DFS, O(k + e); the blocks themselves come from networkx when this fails."""
    members = sorted(inner)
    root = members[0]
    disc = {root: 0}
    low = {root: 0}
    stack = [(root, -1, iter(inner[root]))]
    root_children = 0
    while stack:
        u, parent, it = stack[-1]
        for w in it:
            if w not in disc:
                disc[w] = low[w] = len(disc)
                if u == root:
                    root_children += 1
                stack.append((w, u, iter(inner[w])))
                break
            if w != parent and disc[w] < low[u]:
                low[u] = disc[w]
        else:
            stack.pop()
            if parent >= 0:
                if low[u] < low[parent]:
                    low[parent] = low[u]
                if parent != root and low[u] >= disc[parent]:
                    return False          # parent separates u's subtree from the rest
    return len(disc) == len(members) and root_children == 1


def common_neighbour_blocks(adj: list[set[int]] | nx.Graph, i: int, j: int) -> list[frozenset[int]]:
    """Biconnected blocks (>= 3 vertices) of the subgraph induced by N(i) & N(j).

    Set intersections (C-level) give the common neighbours C and each one's neighbours
    inside C; G[C] is peeled to its 2-core (exact for blocks of >= 3 vertices). Two exact
    fast paths avoid building a graph for the common case that the core is a single block:
    minimum degree >= k/2 (Dirac's theorem: Hamiltonian, hence 2-connected), and one
    lowpoint DFS finding no articulation point. Otherwise networkx (Hopcroft-Tarjan)
    computes the blocks of the core. Set intersections rather than a graph search per candidate
    pair, because this runs for every measured pair of every slot.
    """
    if isinstance(adj, nx.Graph):
        nx_adj = adj.adj
        C = set(nx_adj[i]) & set(nx_adj[j])
        if len(C) < 3:
            return []
        inner = {u: set(nx_adj[u]) & C for u in C}
    else:                         # sets already: intersected without copies
        C = adj[i] & adj[j]
        k = len(C)
        if k < 3:
            return []
        # Dirac without G[C]: u in C has at most len(adj) - k neighbours outside C, so its
        # degree inside C is at least deg(u) - (len(adj) - k). If that bound is >= k/2 for
        # every u, G[C] is 2-connected (and nothing peels): the answer below, found without
        # one intersection per common neighbour (the dense slots of the tracking regime).
        if 2 * (min(len(adj[u]) for u in C) - (len(adj) - k)) >= k:
            return [frozenset(C)]
        inner = {u: adj[u] & C for u in C}
    # Peel to the 2-core: a vertex of inner degree <= 1 lies on no cycle, so in no block of
    # >= 3 vertices, and removing it changes no such block (exact).
    weak = [u for u, x in inner.items() if len(x) <= 1]
    while weak:
        u = weak.pop()
        if u not in inner:
            continue
        for w in inner.pop(u):
            x = inner[w]
            x.discard(u)
            if len(x) == 1:
                weak.append(w)
    k = len(inner)
    if k < 3:
        return []
    C = set(inner)
    low = min(len(x) for x in inner.values())
    if 2 * low >= k or _two_connected(inner):
        return [frozenset(C)]
    h = nx.Graph()
    h.add_nodes_from(C)
    h.add_edges_from((u, v) for u, vs in inner.items() for v in vs if u < v)
    return [frozenset(b) for b in nx.biconnected_components(h) if len(b) >= 3]


def detect_stars(graph: RangeGraph | nx.Graph) -> list[Star]:
    """All distinct 2-4-stars of the graph (Algorithm 1), in a deterministic order."""
    if isinstance(graph, RangeGraph):
        adj = graph.adjacency
        edges = graph.edges.tolist()
    else:
        adj = {u: set(graph[u]) for u in graph.nodes}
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
