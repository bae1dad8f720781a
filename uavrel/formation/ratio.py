"""Redundant ratio (2018 paper Definition 9) and LMCC merging (Algorithm 2, eqs. 6-8,
Theorems 3-4).

r(G) = (m - (3n - 6)) / C(n, 2) = 2 (m - (3n - 6)) / (n (n - 1)): the share of a
component's possible pairs that are redundant beyond the 3n - 6 independent edges of a
rigid graph in R^3.

Merging: two components may merge only if they share at least 4 vertices (Theorem 3:
otherwise the union cannot have a higher ratio; Theorem 4: four shared generic vertices
keep the union globally rigid) and the union's ratio exceeds both (eq. 6). The union is
the subgraph induced by the union of the vertex sets (every measured pair inside it is a
constraint of its local realisation). Greedy order: among the admissible pairs, the one
whose union has the highest ratio merges first; repeat until no pair is admissible. (The
printed Algorithm 2 stops as soon as the globally best union fails eq. 6; we keep
merging the admissible pairs, which is what the text's "merge any two components that
... satisfy (6)" asks for.) Shared vertices are assumed non-co-planar (generic random
positions); this is not checked.
"""

from __future__ import annotations

import heapq

from uavrel.formation.rangegraph import RangeGraph


def redundant_ratio(n_vertices: int, m_edges: int) -> float:
    """Definition 9; 0 for fewer than 2 vertices."""
    if n_vertices < 2:
        return 0.0
    return 2.0 * (m_edges - (3 * n_vertices - 6)) / (n_vertices * (n_vertices - 1))


def induced_edge_count(adj: list[set[int]], nodes: frozenset[int]) -> int:
    return sum(len(adj[v] & nodes) for v in nodes) // 2


def component_ratio(adj: list[set[int]], nodes: frozenset[int]) -> float:
    return redundant_ratio(len(nodes), induced_edge_count(adj, nodes))


def _bits(nodes) -> int:
    out = 0
    for v in nodes:
        out |= 1 << v
    return out


def _edge_count_bits(adj_bits: list[int], nodes_bits: int) -> int:
    """Edges induced on a vertex set given as a bitset (each counted once)."""
    total, rest = 0, nodes_bits
    while rest:
        low = rest & -rest
        total += (adj_bits[low.bit_length() - 1] & nodes_bits).bit_count()
        rest ^= low
    return total // 2


def _union_edge_count(adj_bits: list[int], a: int, ea: int, b: int, eb: int) -> int:
    """Edges induced on a | b from the cached counts ea, eb: the edges inside the larger
    side plus those touching the (small) difference D, so the cost is O(|D|), not O(|a|+|b|):
    e(a | b) = e(b) + sum_{v in D} |N(v) & (a | b)| - e(D), with D = a - b (or the mirror)."""
    da, db = a & ~b, b & ~a
    if db.bit_count() < da.bit_count():
        a, b, ea, eb, da = b, a, eb, ea, db
    u = a | b
    total, rest = 0, da
    while rest:
        low = rest & -rest
        total += (adj_bits[low.bit_length() - 1] & u).bit_count()
        rest ^= low
    return eb + total - _edge_count_bits(adj_bits, da)


def merge_components(graph: RangeGraph, components: list[frozenset[int]],
                     min_shared: int = 4) -> list[frozenset[int]]:
    """Algorithm 2 (greedy LMCC merging); returns the merged vertex sets, largest first."""
    adj = graph.adjacency
    adj_bits = [_bits(a) for a in adj]
    comps: dict[int, frozenset[int]] = dict(enumerate(components))
    cbits = {c: _bits(s) for c, s in comps.items()}
    ecount = {c: _edge_count_bits(adj_bits, cbits[c]) for c in comps}
    ratio = {c: redundant_ratio(len(s), ecount[c]) for c, s in comps.items()}
    members: dict[int, set[int]] = {}
    for c, s in comps.items():
        for v in s:
            members.setdefault(v, set()).add(c)
    heap: list[tuple[float, int, int]] = []
    next_id = len(components)

    def push_candidates(c: int, only_above: bool = False) -> None:
        bc = cbits[c]
        for o in sorted(set().union(*(members[v] for v in comps[c]))):
            if o == c or (only_above and o < c):
                continue
            if (bc & cbits[o]).bit_count() >= min_shared:
                ub = cbits[c] | cbits[o]
                e_union = _union_edge_count(adj_bits, cbits[c], ecount[c], cbits[o], ecount[o])
                r_union = redundant_ratio(ub.bit_count(), e_union)
                if r_union > max(ratio[c], ratio[o]):
                    heapq.heappush(heap, (-r_union, min(c, o), max(c, o)))

    for c in list(comps):
        push_candidates(c, only_above=True)           # each initial pair once
    while heap:
        _, a, b = heapq.heappop(heap)
        if a not in comps or b not in comps:
            continue                                   # stale: one side already merged
        union = comps.pop(a) | comps.pop(b)
        for v in union:
            members[v].discard(a); members[v].discard(b); members[v].add(next_id)
        comps[next_id] = union
        cbits[next_id] = cbits.pop(a) | cbits.pop(b)
        ecount[next_id] = _edge_count_bits(adj_bits, cbits[next_id])
        ratio[next_id] = redundant_ratio(len(union), ecount[next_id])
        push_candidates(next_id)
        next_id += 1
    return sorted(comps.values(), key=lambda s: (-len(s), sorted(s)))
