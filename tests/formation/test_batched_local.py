"""Stacked and shared computations of the local fits (mds.*_many, patches.mds_starts,
patches.local_coordinates_many, stitch.prepare): each must give what the one-at-a-time
form gives."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from uavrel.formation.mds import classical_mds, classical_mds_many, complete_local, complete_local_many
from uavrel.formation.patches import (build_patches, local_coordinates, local_coordinates_many,
                                      mds_starts)
from uavrel.formation.rangegraph import RangeGraph, measure_ranges
from uavrel.formation.stitch import StitchConfig, prepare, stitch


def _graph(n: int, radius: float, seed: int) -> RangeGraph:
    rng = np.random.default_rng(seed)
    return measure_ranges(rng.uniform(0, 60, size=(n, 3)), radius, 0.5, rng)


def test_stacked_completion_and_mds_equal_one_at_a_time():
    rng = np.random.default_rng(5)
    X = rng.uniform(0, 40, size=(4, 9, 3))
    D = np.linalg.norm(X[:, :, None] - X[:, None], axis=3)
    known = D < 30
    known |= np.transpose(known, (0, 2, 1))
    C = complete_local_many(D, known)
    for s in range(4):
        assert np.array_equal(C[s], complete_local(D[s], known[s]))
        assert np.array_equal(classical_mds_many(C)[s], classical_mds(C[s]))


def test_mds_starts_edges_are_those_of_the_induced_graph():
    g = _graph(25, 30, 1)
    sets = [np.array([7, 2, 11, 3, 19]), np.arange(25)[::-1], np.array([0, 1])]
    for nodes, (X, e, d) in zip(sets, mds_starts(g, sets)):
        sub = g.induced(nodes)
        assert np.array_equal(e, sub.edges) and np.array_equal(d, sub.d_m)
        assert X.shape == (len(nodes), 3)


def test_a_repeated_vertex_set_is_fitted_once_and_reordered():
    # a complete graph: every patch {i} + N(i) is the whole vertex set, in another order
    rng = np.random.default_rng(2)
    P = rng.uniform(0, 20, size=(8, 3))
    pairs = [(i, j, float(np.linalg.norm(P[i] - P[j]) + rng.normal(0, 0.3)))
             for i, j in itertools.combinations(range(8), 2)]
    g = RangeGraph.from_pairs(8, pairs)
    sets = [np.array([i] + [j for j in range(8) if j != i]) for i in range(8)]
    got = local_coordinates_many(g, sets)
    first = got[0][0]
    for nodes, (X, e) in zip(sets, got):
        pos = np.argsort(sets[0])
        assert np.array_equal(X, first[pos[nodes]])            # rows of the first fit
        assert np.array_equal(e, g.induced(nodes).edges)       # its own local edges
        # and the fit it would get alone, up to the local frame's O(3) gauge
        alone, _ = local_coordinates(g, nodes)
        D = lambda Y: np.linalg.norm(Y[:, None] - Y[None], axis=2)
        np.testing.assert_allclose(D(X), D(alone), atol=1e-6)


def test_prepared_system_gives_the_same_stitch_and_must_match():
    g = _graph(30, 32, 4)
    sub = g.induced(g.largest_component())
    comps = build_patches(sub)
    cfg = StitchConfig(init="mdsmap", max_iter=10)
    system = prepare(sub.n, comps)
    a = stitch(sub.n, comps, cfg, sub)
    b = stitch(sub.n, comps, cfg, sub, system=system)
    assert np.array_equal(a.positions, b.positions) and a.energy == b.energy
    with pytest.raises(ValueError):
        stitch(sub.n, list(comps), cfg, sub, system=system)


def test_a_shared_set_of_a_sparse_graph_is_fitted_as_listed():
    # nodes 0 and 1 see exactly each other and 2, 3, 4: patches {0} + N(0) and {1} + N(1)
    # are one vertex set, but the graph is not complete, so each is fitted in its own order
    rng = np.random.default_rng(6)
    P = rng.uniform(0, 20, size=(7, 3))
    edges = [(0, 1), (0, 2), (0, 3), (0, 4), (1, 2), (1, 3), (1, 4), (2, 3), (3, 4), (4, 5),
             (5, 6), (2, 6)]
    g = RangeGraph.from_pairs(7, [(i, j, float(np.linalg.norm(P[i] - P[j]))) for i, j in edges])
    s0, s1 = np.array([0, 1, 2, 3, 4]), np.array([1, 0, 2, 3, 4])
    both = local_coordinates_many(g, [s0, s1])
    for nodes, (X, e) in zip((s0, s1), both):
        (alone, e1), = local_coordinates_many(g, [nodes])
        assert np.array_equal(X, alone) and np.array_equal(e, e1)
