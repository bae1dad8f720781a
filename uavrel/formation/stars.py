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


def _bits(nodes) -> int:
    out = 0
    for v in nodes:
        out |= 1 << int(v)
    return out


def _members(bits: int) -> list[int]:
    out = []
    while bits:
        low = bits & -bits
        out.append(low.bit_length() - 1)
        bits ^= low
    return out


def _connected(adjb: list[int], mask: int) -> bool:
    """Whether the subgraph induced on the bitset ``mask`` is connected (bitset BFS)."""
    if not mask:
        return True
    reach = frontier = mask & -mask
    while frontier:
        nxt = 0
        for v in _members(frontier):
            nxt |= adjb[v]
        frontier = nxt & mask & ~reach
        reach |= frontier
    return reach == mask


def _two_connected(adjb: list[int], mask: int, members: list[int]) -> bool:
    """Exact test: G[mask] (>= 3 vertices) is connected and has no articulation point, i.e.
    it is 2-connected (one block). One iterative Hopcroft-Tarjan lowpoint DFS, O(k + e)
    (it replaced k + 1 bitset BFS's, one per removed vertex: 4x faster on the runtime
    benchmark's graphs); the blocks themselves still come from networkx when this fails."""
    nbrs = {u: _members(adjb[u] & mask) for u in members}
    root = members[0]
    disc = {root: 0}
    low = {root: 0}
    stack = [(root, -1, iter(nbrs[root]))]
    root_children = 0
    while stack:
        u, parent, it = stack[-1]
        for w in it:
            if w not in disc:
                disc[w] = low[w] = len(disc)
                if u == root:
                    root_children += 1
                stack.append((w, u, iter(nbrs[w])))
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


def common_neighbour_blocks(adj: list[set[int]] | nx.Graph, i: int, j: int,
                            adjb: list[int] | None = None) -> list[frozenset[int]]:
    """Biconnected blocks (>= 3 vertices) of the subgraph induced by N(i) & N(j).

    ``adjb`` (optional): the adjacency as integer bitsets (bit v of adjb[u] set iff u ~ v),
    which makes the set operations cheap. Two exact fast paths avoid building a graph for
    the common case that G[C] is a single block: minimum degree >= |C|/2 (Dirac's theorem:
    Hamiltonian, hence 2-connected), and a bitset test that G[C] stays connected after
    removing any one vertex; fewer than 3 edges in G[C] means no block at all. Otherwise
    networkx (Hopcroft-Tarjan) computes the blocks.
    """
    if adjb is None:
        if isinstance(adj, nx.Graph):
            nodes = list(adj.nodes)
            adjb = [0] * (max(nodes) + 1 if nodes else 0)
            for u in nodes:
                adjb[u] = _bits(adj[u])
        else:
            adjb = [_bits(a) for a in adj]
    cb = adjb[i] & adjb[j]
    k = cb.bit_count()
    if k < 3:
        return []
    common = _members(cb)
    inner = [(adjb[u] & cb).bit_count() for u in common]
    if sum(inner) < 6:
        return []                 # fewer than 3 edges: no cycle, so no block of >= 3 vertices
    low = min(inner)
    if 2 * low >= k or (low >= 2 and _two_connected(adjb, cb, common)):
        return [frozenset(common)]  # (a vertex of inner degree < 2 rules out one block)
    h = nx.Graph()
    h.add_nodes_from(common)
    h.add_edges_from((u, v) for u in common for v in _members(adjb[u] & cb) if u < v)
    return [frozenset(b) for b in nx.biconnected_components(h) if len(b) >= 3]


def detect_stars(graph: RangeGraph | nx.Graph) -> list[Star]:
    """All distinct 2-4-stars of the graph (Algorithm 1), in a deterministic order."""
    if isinstance(graph, RangeGraph):
        adjb = [_bits(a) for a in graph.adjacency]
        edges = graph.edges.tolist()
    else:
        nodes = list(graph.nodes)
        adjb = [0] * (max(nodes) + 1 if nodes else 0)
        for u in nodes:
            adjb[u] = _bits(graph[u])
        edges = sorted((min(u, v), max(u, v)) for u, v in graph.edges())
    seen: set[frozenset[int]] = set()
    out: list[Star] = []
    for i, j in edges:
        for block in sorted(common_neighbour_blocks(None, i, j, adjb), key=sorted):
            nodes = frozenset(block | {i, j})
            if nodes not in seen:
                seen.add(nodes)
                out.append(Star((i, j), nodes))
    return out
