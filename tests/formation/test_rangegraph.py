"""RangeGraph construction from measured (i, j, d) triples."""

from __future__ import annotations

import numpy as np

from uavrel.formation.rangegraph import RangeGraph, measure_ranges


def test_from_pairs_orders_edges_and_averages_duplicates():
    g = RangeGraph.from_pairs(4, [(3, 1, 2.0), (0, 2, 5.0), (1, 3, 4.0), (2, 2, 9.0), (2, 0, 5.5),
                                  (1, 0, 1.25)])
    assert g.edges.tolist() == [[0, 1], [0, 2], [1, 3]]
    assert np.allclose(g.d_m, [1.25, 5.25, 3.0])
    assert g.edges.dtype.kind == "i"


def test_from_pairs_keeps_distances_exactly_without_duplicates():
    d = [10.123456789012345, 3.3333333333333335, 7.0]
    g = RangeGraph.from_pairs(3, [(1, 2, d[0]), (0, 1, d[1]), (2, 0, d[2])])
    assert g.edges.tolist() == [[0, 1], [0, 2], [1, 2]]
    assert g.d_m.tolist() == [d[1], d[2], d[0]]


def test_from_pairs_of_nothing_is_an_empty_graph():
    for pairs in ([], [(1, 1, 3.0)]):
        g = RangeGraph.from_pairs(2, pairs)
        assert g.m == 0 and g.edges.shape == (0, 2) and g.adjacency == [set(), set()]


def test_components_match_networkx():
    import networkx as nx

    rng = np.random.default_rng(0)
    for _ in range(40):
        n = int(rng.integers(1, 30))
        g = measure_ranges(rng.uniform(0, 100, size=(n, 3)), float(rng.uniform(5, 60)), 1.0, rng)
        ref = [np.array(sorted(c), dtype=int) for c in nx.connected_components(g.nx_graph)]
        want = sorted((c for c in ref if len(c) >= 2), key=lambda c: (-len(c), c[0]))
        got = g.components(2)
        assert len(got) == len(want) and all(np.array_equal(a, b) for a, b in zip(got, want))
        big = max(nx.connected_components(g.nx_graph), key=lambda c: (len(c), -min(c)))
        assert g.largest_component().tolist() == sorted(big)
