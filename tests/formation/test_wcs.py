"""WCS's LMCC sets: the per-topology memo gives what a fresh computation gives."""

from __future__ import annotations

from uavrel.formation import wcs as W
from uavrel.formation.generate import rng_for, static_topology
from uavrel.formation.rangegraph import RangeGraph, measure_ranges


def test_lmcc_memo_matches_a_fresh_computation_and_ignores_distances():
    X = static_topology(30, (100.0, 100.0, 100.0), rng_for(7, "t", 0))
    g = measure_ranges(X, 45.0, 1.0, rng_for(7, "r", 0))
    W._LMCC_MEMO.clear()
    fresh = W._lmcc_sets(g, True)
    assert fresh[0] and fresh[1] > 0                   # the graph has LMCCs to find
    first = W.lmcc_sets(g, True)
    again = W.lmcc_sets(RangeGraph(g.n, g.edges.copy(), g.d_m + 3.0), True)   # same topology
    assert first == fresh and again == fresh and len(W._LMCC_MEMO) == 1
    first[0].pop()                                     # a caller editing its list ...
    assert W.lmcc_sets(g, True) == fresh               # ... does not edit the memo
    assert W.lmcc_sets(g, False) == W._lmcc_sets(g, False)                   # its own key
    fewer = RangeGraph(g.n, g.edges[1:], g.d_m[1:])
    assert W.lmcc_sets(fewer, True) == W._lmcc_sets(fewer, True)
    for k in range(W._LMCC_MEMO_SIZE + 3):                                   # bounded
        W.lmcc_sets(RangeGraph(g.n, g.edges[k + 2:], g.d_m[k + 2:]), True)
    assert len(W._LMCC_MEMO) == W._LMCC_MEMO_SIZE
