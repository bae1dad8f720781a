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


def test_a_formation_flight_follows_its_arc_and_each_uav_wanders_smoothly() -> None:
    """flight: the formation centre flies the arc of its velocity and turn rate, every UAV turning with
    it; each UAV's offset from its slot is bounded by twice the amplitude and changes by at most
    2 pi / 20 s x amplitude x period_s per axis from one period to the next."""
    motion = {"model": "flight", "periods": 40, "period_s": 1.0, "velocity_mps": [5.0, 0.0, 0.0],
              "turn_rate_deg_s": 3.0, "sigma_m": 1.0, "yaw_sigma_deg": 2.0}
    s = parse_scenario({"n_uavs": 9, "formation": {"kind": "grid"}, "motion": motion})
    rigid = parse_scenario({"n_uavs": 9, "formation": {"kind": "grid"},
                            "motion": {**motion, "sigma_m": 0.0, "yaw_sigma_deg": 0.0}})
    w, r = World(s), World(rigid)
    c0 = r.positions(0).mean(axis=0)
    for k in (10, 30):
        t, wr = k * 1.0, np.radians(3.0)
        # the centre on the arc: radius v / w about (c0 + (0, v / w))
        centre = np.array([c0[0] + 5.0 / wr * np.sin(wr * t), c0[1] + 5.0 / wr * (1 - np.cos(wr * t)), c0[2]])
        assert np.allclose(r.positions(k).mean(axis=0), centre, atol=1e-9)
        # the rigid formation keeps its shape; every UAV has turned by the formation's yaw
        assert np.allclose(r.distance_matrix(k), r.distance_matrix(0), atol=1e-9)
        for i, p in r.poses(k).items():
            assert abs(geodesic_deg(p.R, r.poses(0)[i].R) - 3.0 * t) < 1e-6
    prev = None
    for k in range(40):
        off = w.positions(k) - r.positions(k)
        assert np.abs(off).max() <= 2.0 + 1e-9
        if prev is not None:
            assert np.abs(off - prev).max() <= 2 * np.pi / 20.0 * 1.0 + 1e-9
        prev = off
    assert np.allclose(w.positions(0), r.positions(0))
    assert np.abs(w.positions(20) - r.positions(20)).max() > 0.1
