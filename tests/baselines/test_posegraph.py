"""Pose-graph arrays, the contiguous split and the SE-Sync objective."""

from __future__ import annotations


import numpy as np
import pytest
from g2o_data import g2o_path

from uavrel.baselines.posegraph import contiguous_split, from_g2o, sesync_cost
from uavrel.graph.g2o import read_g2o, sesync_objective



def _graph(name: str):
    p = g2o_path(name)
    return read_g2o(p)


def test_cost_matches_the_record_based_objective():
    g = _graph("smallGrid3D.g2o")
    pg = from_g2o(g)
    assert sesync_cost(pg, pg.R0, pg.t0) == pytest.approx(sesync_objective(g, g.poses), rel=1e-12)


def test_contiguous_split_sizes_and_separators():
    pg = from_g2o(_graph("tinyGrid3D.g2o"))
    s = contiguous_split(pg.n, 3)
    assert s.sizes == [3, 3, 3] and list(s.owner) == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    sep = s.separator(pg)
    assert np.all((s.owner[pg.i] != s.owner[pg.j]) == sep)
    nb = s.neighbours(pg)
    assert all(a not in nb[a] for a in nb)
    for a in nb:
        for b in nb[a]:
            assert len(s.referenced(pg, a, b)) > 0


@pytest.mark.parametrize("k", [0, 10])
def test_split_rejects_bad_robot_counts(k):
    with pytest.raises(ValueError, match="robots"):
        contiguous_split(9, k)


def test_a_bad_parameter_is_named_with_its_value():
    """A user's bad setting gets a message naming that setting and its value, not every rule."""
    import pytest

    from uavrel.baselines.asapp import AsappParams
    from uavrel.baselines.linear_gs import GsParams

    with pytest.raises(ValueError, match=r"^eta -1.0 \(need >= 0\)$"):
        GsParams(eta=-1.0)
    with pytest.raises(ValueError, match=r"^loss 1.5 \(need 0 <= loss < 1\)$"):
        AsappParams(loss=1.5)
