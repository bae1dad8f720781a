"""The uniquely localisable part of a range graph: a certified globally rigid component.

Range-only localisation can only be right, up to an isometry, on nodes whose positions the
ranges determine uniquely, i.e. on a generically globally rigid (GGR) subgraph. Sparse
network localisation papers therefore score the localisable nodes; a floppy appendage
(a node with 1-3 ranges, a chain hanging on a bridge) has a continuum (or a mirror pair)
of placements, and every method's error there is arbitrary. This module finds a large
GGR vertex set with three sufficient conditions, so every method is scored on the same
nodes, independent of what any method did:

- seeds: 4-cliques (K4 is GGR in R^3) and 2-4-stars (Theorem 1 of the 2018 paper;
  ``stars.detect_stars``);
- trilateration: a vertex with >= 4 neighbours in a GGR set extends it (Eren et al. 2004);
- gluing: two GGR sets sharing >= 4 (generic) vertices have a GGR union (the fact behind
  Theorem 4 of the paper).

The result is a lower bound on the true largest GGR component (global rigidity in R^3
has no known combinatorial test); it is exact for what it certifies.
"""

from __future__ import annotations

import itertools

import numpy as np

from uavrel.formation.rangegraph import RangeGraph
from uavrel.formation.stars import detect_stars


def _close(adj: list[set[int]], s: set[int]) -> set[int]:
    """Trilateration closure: add vertices with >= 4 neighbours in the set until none."""
    s = set(s)
    changed = True
    while changed:
        changed = False
        cand = set().union(*(adj[v] for v in s)) - s
        for u in sorted(cand):
            if len(adj[u] & s) >= 4:
                s.add(u)
                changed = True
    return s


def _seeds(g: RangeGraph) -> list[set[int]]:
    adj = g.adjacency
    out: list[set[int]] = [set(st.nodes) for st in detect_stars(g)]
    for i, j in g.edges.tolist():
        common = sorted(adj[i] & adj[j])
        for u, v in itertools.combinations(common, 2):
            if v in adj[u] and u > j:        # each K4 once: i < j < u < v
                out.append({i, j, u, v})
    return out


def globally_rigid_sets(g: RangeGraph) -> list[set[int]]:
    """Maximal certified GGR vertex sets (>= 4 vertices), largest first."""
    adj = g.adjacency
    sets: list[set[int]] = []
    for seed in _seeds(g):
        if any(seed <= s for s in sets):
            continue
        sets.append(_close(adj, seed))
    merged = True
    while merged:                                 # glue sets sharing >= 4 vertices
        merged = False
        for a in range(len(sets)):
            for b in range(a + 1, len(sets)):
                if len(sets[a] & sets[b]) >= 4:
                    sets[a] = _close(adj, sets[a] | sets.pop(b))
                    merged = True
                    break
            if merged:
                break
    return sorted(sets, key=lambda s: (-len(s), min(s)))


def localisable_nodes(g: RangeGraph) -> np.ndarray:
    """Sorted node indices of the largest certified GGR set (empty if there is none)."""
    sets = globally_rigid_sets(g)
    return np.array(sorted(sets[0]), dtype=int) if sets else np.zeros(0, dtype=int)
