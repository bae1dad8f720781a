"""RangeGraph construction from measured (i, j, d) triples."""

from __future__ import annotations

import numpy as np

from uavrel.formation.rangegraph import RangeGraph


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
