from __future__ import annotations

import numpy as np

from uavrel.lie import geodesic_deg
from uavrel.scenario import parse_scenario
from uavrel.world.truth import World


def test_formations_are_deterministic_and_respect_separation() -> None:
    for kind in ("random_box", "grid", "staggered", "line"):
        s = parse_scenario({"n_uavs": 12, "formation": {"kind": kind, "box_m": [250, 250]}})
        a, b = World(s).positions(), World(s).positions()
        assert np.array_equal(a, b)
    s = parse_scenario({"n_uavs": 12, "formation": {"min_separation_m": 30, "box_m": [250, 250]}})
    d = World(s).distance_matrix()
    assert np.min(d[np.triu_indices(12, 1)]) >= 30


def test_staggered_rows_form_a_triangular_lattice() -> None:
    """Without jitter every interior UAV has six neighbours at the spacing (a square grid: four)."""
    s = parse_scenario({"n_uavs": 25, "formation": {"kind": "staggered", "spacing_m": 25, "jitter_m": 0,
                                                     "altitude_m": [120, 120]}})
    d = World(s).distance_matrix()
    near = (np.abs(d - 25.0) < 1e-6).sum(axis=1)
    assert near.max() == 6
    assert np.min(d[np.triu_indices(25, 1)]) > 25.0 - 1e-6
    grid = parse_scenario({"n_uavs": 25, "formation": {"kind": "grid", "spacing_m": 25, "jitter_m": 0,
                                                        "altitude_m": [120, 120]}})
    assert (np.abs(World(grid).distance_matrix() - 25.0) < 1e-6).sum(axis=1).max() == 4


def test_radio_graph_is_connected_and_seed_changes_world() -> None:
    s = parse_scenario({"n_uavs": 15, "formation": {"box_m": [300, 300]}})
    comm = World(s).comm_neighbours()
    seen, todo = {1}, [1]
    while todo:
        for j in comm[todo.pop()]:
            if j not in seen:
                seen.add(j)
                todo.append(j)
    assert seen == set(range(1, 16))
    s2 = parse_scenario({"n_uavs": 15, "seed": 2, "formation": {"box_m": [300, 300]}})
    assert not np.allclose(World(s).positions(), World(s2).positions())


def test_uav1_frame_and_brownian_motion() -> None:
    s = parse_scenario({"n_uavs": 6, "formation": {"box_m": [150, 150]},
                        "motion": {"model": "brownian", "sigma_m": 2.0, "periods": 5}})
    w = World(s)
    p1 = w.poses_uav1(0)[1]
    assert np.allclose(p1.t, 0) and geodesic_deg(p1.R, np.eye(3)) < 1e-9
    steps = w.positions(3) - w.positions(2)
    assert 0.5 < np.std(steps) < 4.0
    assert np.array_equal(w.positions(3), World(s).positions(3))
    # relative geometry is frame-independent
    a, b = w.poses(0), w.poses_uav1(0)
    assert np.isclose(np.linalg.norm(a[2].t - a[3].t), np.linalg.norm(b[2].t - b[3].t))
