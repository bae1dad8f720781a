"""2-4-star detection (Algorithm 1), the redundant ratio (Definition 9) and LMCC merging."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest

from uavrel.formation.rangegraph import RangeGraph, measure_ranges
from uavrel.formation.ratio import merge_components, redundant_ratio
from uavrel.formation.stars import common_neighbour_blocks, detect_stars


def _rg(n: int, edges) -> RangeGraph:
    return RangeGraph.from_pairs(n, [(i, j, 1.0) for i, j in edges])


def test_known_2_4_star_found():
    # centres 0, 1 joined to each other and to 2..5; 2-3-4-5 is a 4-cycle (2-connected)
    edges = [(0, 1)] + [(c, v) for c in (0, 1) for v in range(2, 6)] + [(2, 3), (3, 4), (4, 5), (5, 2)]
    stars = detect_stars(_rg(6, edges))
    assert frozenset(range(6)) in {s.nodes for s in stars}
    g = nx.Graph(edges)
    assert nx.node_connectivity(g) >= 4          # Theorem 2: a 4-connected 2-star


def test_two_star_not_4_connected_rejected():
    # centres 0, 1 with common neighbours 2-3-4 forming a path: G - {0,1} is not 2-connected
    edges = [(0, 1)] + [(c, v) for c in (0, 1) for v in (2, 3, 4)] + [(2, 3), (3, 4)]
    g = nx.Graph(edges)
    assert nx.node_connectivity(g) < 4
    assert detect_stars(_rg(5, edges)) == []
    # the bridge blocks networkx reports (dyads) are exactly what must not count
    assert all(len(b) == 2 for b in nx.biconnected_components(g.subgraph([2, 3, 4])))
    assert common_neighbour_blocks(g, 0, 1) == []


def test_two_blocks_give_two_stars_sharing_the_centres():
    # common neighbours of (0,1): triangle 2-3-4 and triangle 4-5-6 joined at vertex 4
    tri = [(2, 3), (3, 4), (4, 2), (4, 5), (5, 6), (6, 4)]
    edges = [(0, 1)] + [(c, v) for c in (0, 1) for v in range(2, 7)] + tri
    found = {s.nodes for s in detect_stars(_rg(7, edges)) if {0, 1} <= s.nodes}
    assert frozenset({0, 1, 2, 3, 4}) in found and frozenset({0, 1, 4, 5, 6}) in found


def test_detected_stars_are_4_connected_on_random_graphs():
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 60, size=(40, 3))
    pairs = [(i, j, 1.0) for i, j in itertools.combinations(range(40), 2)
             if np.linalg.norm(X[i] - X[j]) < 25]
    g = RangeGraph.from_pairs(40, pairs)
    stars = detect_stars(g)
    assert stars
    for s in stars[:30]:
        assert nx.node_connectivity(g.nx_graph.subgraph(s.nodes)) >= 4


def test_redundant_ratio_formula():
    # K5: m = 10, 3n - 6 = 9, C(5,2) = 10  ->  0.1
    assert redundant_ratio(5, 10) == pytest.approx(0.1)
    # K6: m = 15, 3n - 6 = 12, C(6,2) = 15 -> 3/15
    assert redundant_ratio(6, 15) == pytest.approx(0.2)
    # a minimally rigid graph has no redundant edge
    assert redundant_ratio(7, 15) == pytest.approx(0.0)
    assert redundant_ratio(8, 20) == pytest.approx(2 * (20 - 18) / (8 * 7))


def test_merging_needs_four_shared_vertices():
    # two 6-sets sharing 3 vertices inside a K9: the union (K9, r = 5/12) beats both K6
    # (r = 0.2) by eq. 6, yet only 3 shared vertices: Theorem 3/4 forbid the merge
    a, b = set(range(0, 6)), set(range(3, 9))
    g = _rg(9, itertools.combinations(range(9), 2))
    assert redundant_ratio(9, 36) > redundant_ratio(6, 15)
    merged = merge_components(g, [frozenset(a), frozenset(b)])
    assert sorted(map(len, merged)) == [6, 6]                 # 3 shared: never merged

    # share 4 vertices and add the cross edges: union is denser, so it merges
    a, b = set(range(0, 6)), set(range(2, 8))
    edges = set(itertools.combinations(range(8), 2)) - {(0, 6), (0, 7), (1, 6)}
    g = _rg(8, edges)
    merged = merge_components(g, [frozenset(a), frozenset(b)])
    assert merged == [frozenset(range(8))]
    assert redundant_ratio(8, len(edges)) > redundant_ratio(6, 15)


def test_merging_requires_a_higher_ratio():
    # K7 (r = 2/7) and K5 (r = 0.1) sharing 4 vertices, no cross edges: the union (n = 8,
    # m = 25, r = 0.25) is below the K7's ratio, so eq. 6 forbids the merge
    a, b = frozenset(range(7)), frozenset({3, 4, 5, 6, 7})
    edges = {tuple(sorted(e)) for s in (a, b) for e in itertools.combinations(s, 2)}
    g = _rg(8, edges)
    assert redundant_ratio(8, 25) < redundant_ratio(7, 21)
    assert sorted(map(len, merge_components(g, [a, b]))) == [5, 7]


def test_block_fast_path_matches_networkx():
    rng = np.random.default_rng(11)
    for trial in range(150):
        n = int(rng.integers(5, 14))
        p = rng.uniform(0.05, 1.0)      # sparse ones exercise the 2-core peel
        edges = [(0, 1)] + [(c, v) for c in (0, 1) for v in range(2, n)]
        edges += [(u, v) for u, v in itertools.combinations(range(2, n), 2) if rng.uniform() < p]
        g = nx.Graph(edges)
        want = {frozenset(b) for b in nx.biconnected_components(g.subgraph(range(2, n))) if len(b) >= 3}
        assert set(common_neighbour_blocks(g, 0, 1)) == want


def test_contained_components_are_dropped():
    from uavrel.formation.wcs import WcsConfig, drop_contained_sets, wcs_components
    a, b, c = frozenset({0, 1, 2, 3, 4}), frozenset({0, 1, 2, 3}), frozenset({3, 4, 5, 6, 7})
    assert drop_contained_sets([b, a, c]) == [a, c]
    rng = np.random.default_rng(5)
    X = rng.uniform(0, 60, size=(30, 3))
    g = measure_ranges(X, 35.0, 0.0, rng)
    comps, _, n_lmcc = wcs_components(g, WcsConfig())
    lmccs = [frozenset(c.nodes.tolist()) for c in comps if c.kind == "lmcc"]
    patches = [frozenset(c.nodes.tolist()) for c in comps if c.kind == "patch"]
    assert n_lmcc == len(lmccs) > 0
    assert not any(x < y for x in lmccs for y in lmccs)
    assert not any(p <= l for p in patches for l in lmccs)
    full, _, _ = wcs_components(g, WcsConfig(drop_contained=False, patches="all"))
    assert len(comps) < len(full)
