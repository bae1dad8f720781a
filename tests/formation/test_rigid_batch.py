"""Certified globally rigid sets (rigid.py) and the batched SMACOF (stress.smacof_batch)."""

from __future__ import annotations

import itertools

import numpy as np

from uavrel.formation.rangegraph import RangeGraph
from uavrel.formation.rigid import globally_rigid_sets, localisable_nodes
from uavrel.formation.stress import smacof, smacof_batch


def _graph(n: int, edges) -> RangeGraph:
    return RangeGraph.from_pairs(n, [(i, j, 1.0) for i, j in edges])


def test_trilateration_grows_a_k4_and_stops_at_a_floppy_node():
    k5 = list(itertools.combinations(range(5), 2))
    g = _graph(7, k5 + [(0, 5), (1, 5), (2, 5), (3, 5),     # 5: four neighbours -> rigid
                        (0, 6), (1, 6), (2, 6)])            # 6: three neighbours -> flips
    assert localisable_nodes(g).tolist() == [0, 1, 2, 3, 4, 5]


def test_two_rigid_sets_glue_only_on_four_shared_vertices():
    a = list(itertools.combinations(range(5), 2))                    # K5 on 0..4
    b3 = list(itertools.combinations([2, 3, 4, 5, 6], 2))            # K5 sharing 3 vertices
    sets = globally_rigid_sets(_graph(7, a + b3))
    assert len(sets) == 2 and {frozenset(s) for s in sets} == {frozenset(range(5)), frozenset(range(2, 7))}
    b4 = list(itertools.combinations([1, 2, 3, 4, 5], 2))            # K5 sharing 4 vertices
    assert localisable_nodes(_graph(6, a + b4)).tolist() == list(range(6))


def test_a_tree_has_no_localisable_part():
    assert len(localisable_nodes(_graph(5, [(0, 1), (1, 2), (2, 3), (3, 4)]))) == 0


def test_batched_smacof_matches_one_at_a_time():
    rng = np.random.default_rng(3)
    X0s, edges, ds, ref = [], [], [], []
    for k in (4, 6, 9, 15, 16):
        P = rng.uniform(0, 30, size=(k, 3))
        e = np.array([(i, j) for i, j in itertools.combinations(range(k), 2) if rng.random() < 0.7])
        d = np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1) + rng.normal(0, 0.5, len(e))
        X0 = P + rng.normal(0, 3, size=P.shape)
        X0s.append(X0); edges.append(e); ds.append(d)
        ref.append(smacof(X0, e, d, max_iter=50, rel_tol=1e-7)[0])
    for got, want in zip(smacof_batch(X0s, edges, ds, 50, 1e-7), ref):
        np.testing.assert_allclose(got, want, atol=1e-6)
