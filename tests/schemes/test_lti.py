"""LTI (section IV-B): the geometry of one placement (schemes/lti.py) and placement through the
node's phases (schedule, trust, layers); Placement on its own is in test_placement.py, frames in
test_frames.py."""

from __future__ import annotations

import numpy as np

from uavrel.graph.measurements import Detection, Range
from uavrel.lie import Pose, R_from_ypr, geodesic_deg
from uavrel.schemes.messages import InitCmd
from uavrel.schemes.node import Node
from uavrel.schemes.nodestate import NodeConfig
from uavrel.schemes.schedule import Phase
from uavrel.sensors.suite import camera_of
from uavrel.scenario import parse_scenario
from uavrel.sim import InProcessExecutor


def test_one_init_packet_per_initialised_node_and_layers_are_hop_counts(quickstart) -> None:
    ex = InProcessExecutor(quickstart)
    ex.run_lti()
    sent = [e for e in ex.record.events if e["ev"] == "sent" and e["type"] == "init"]
    per = {}
    for e in sent:
        per[e["uav"]] = per.get(e["uav"], 0) + 1
    init = {i for i, n in ex.nodes.items() if n.initialised}
    assert set(per) == init and all(v == 1 for v in per.values())
    # layers: hop counts from UAV 1 over the links to initialised nodes (quickstart ranges every
    # radio neighbour, so measurement hops and radio hops agree; tests/test_paper_scenarios.py
    # has a swarm where they differ)
    import networkx as nx
    g = nx.Graph([(i, j) for i in init for j in ex.comm[i] if j in init])
    hops = nx.single_source_shortest_path_length(g, 1)
    assert all(ex.nodes[i].layer == hops[i] + 1 for i in init)


def test_delayed_initialisation_waits_for_a_helpful_message() -> None:
    s = parse_scenario({"n_uavs": 3, "sensors": {"camera": {"fx": 300, "fy": 300, "pitch_down_deg": 0}}})
    cam = camera_of(s)
    truth = {1: Pose.identity(), 2: Pose(R_from_ypr(0.5, 0, 0), np.array([60.0, 10.0, 0.0])),
             3: Pose(R_from_ypr(np.pi, 0, 0), np.array([90.0, 40.0, 0.0]))}
    rng = {(a, b): Range(a, b, float(np.linalg.norm(truth[a].t - truth[b].t)), 0.1) for a, b in [(1, 2), (2, 3), (1, 3)]}
    cfg = NodeConfig(detection_range_m=0.0)
    uv23 = cam.project(cam.world_to_camera(truth[2], truth[3].t))[0]
    own_det = Detection(2, 3, (float(uv23[0]), float(uv23[1])), 2.0)     # pins UAV 2's yaw once 3 is known
    node = Node(2, [rng[(1, 2)], rng[(2, 3)]], [own_det], None, cam, cfg, lambda *a: None)
    lti = Phase(1, "lti", (1,), {1: 0})
    # UAV 1 saw nothing of UAV 2: a range alone cannot place it -> it waits.
    r = node.end_phase(lti, [InitCmd(1, truth[1], 1, (rng[(1, 2)], rng[(1, 3)]), (), None)])
    assert not r.initialised and not r.pending_init
    # UAV 3 (initialised) detected UAV 2 and knows the range: now it can be placed.
    uv = cam.project(cam.world_to_camera(truth[3], truth[2].t))[0]
    det = Detection(3, 2, (float(uv[0]), float(uv[1])), 2.0)
    r = node.end_phase(Phase(2, "lti", (3,), {3: 0}), [InitCmd(3, truth[3], 2, (rng[(1, 3)], rng[(2, 3)]), (det,), None)])
    assert r.initialised and r.pending_init and r.layer == 2
    assert np.linalg.norm(node.pose.t - truth[2].t) < 0.5 and geodesic_deg(node.pose.R, truth[2].R) < 2.0
    msg = node.begin_phase(Phase(3, "lti", (2,), {2: 0}))
    assert isinstance(msg, InitCmd) and msg.src == 2
    assert node.begin_phase(Phase(4, "lti", (2,), {2: 0})) is None      # never a second Init_cmd


def test_common_view_initialisation_is_exact_on_a_perfect_edge() -> None:
    from uavrel.graph.measurements import CommonView
    s = parse_scenario({"n_uavs": 2})
    cam = camera_of(s)
    T1, T2 = Pose.identity(), Pose(R_from_ypr(0.4, 0.01, -0.02), np.array([50.0, -20.0, 5.0]))
    d = float(np.linalg.norm(T2.t))
    e = CommonView(1, 2, T1.R.T @ T2.R, T1.R.T @ (T2.t - T1.t) / d, d, 0.01, 0.01, 0.1, 100)
    node = Node(2, [Range(1, 2, d, 0.1)], [], None, cam, NodeConfig(), lambda *a: e)
    node.end_phase(Phase(1, "lti", (1,), {1: 0}), [InitCmd(1, T1, 1, (Range(1, 2, d, 0.1),), (), None)])
    assert node.init_method == "common_view"
    assert np.linalg.norm(node.pose.t - T2.t) < 1e-6 and geodesic_deg(node.pose.R, T2.R) < 1e-6


def test_a_guess_is_heard_but_never_built_upon() -> None:
    from uavrel.graph.measurements import CommonView
    from uavrel.schemes.messages import TRUST_NONE
    s = parse_scenario({"n_uavs": 3})
    cam = camera_of(s)
    T3, T2 = Pose(np.eye(3), np.array([40.0, 0.0, 0.0])), Pose(R_from_ypr(0.3, 0, 0), np.array([60.0, 30.0, 0.0]))
    d = float(np.linalg.norm(T2.t - T3.t))
    e = CommonView(2, 3, T2.R.T @ T3.R, T2.R.T @ (T3.t - T2.t) / d, d, 0.01, 0.01, 0.1, 100)
    node = Node(2, [Range(2, 3, d, 0.1)], [], None, cam, NodeConfig(), lambda *a: e)
    guess = InitCmd(3, T3, 2, (Range(2, 3, d, 0.1),), (), None, TRUST_NONE)
    r = node.end_phase(Phase(1, "lti", (3,), {3: 0}), [guess])
    assert not r.initialised                       # a perfect edge, but to a guess: wait
    r = node.end_phase(Phase(2, "lti_force", ()), [])
    assert not r.initialised
    r = node.end_phase(Phase(3, "lti_guess", ()), [])
    assert r.initialised and node.guess            # placed from a guess is a guess itself
    node.close_lti()
    assert node.stopped and 3 not in node.graph.neighbours


def _yaw_ctx(ranges: dict[int, float], anchors: dict[int, np.ndarray]):
    from uavrel.schemes.lti import InitContext
    cam = camera_of(parse_scenario({}))
    return InitContext(me=9, poses={k: Pose(np.eye(3), t) for k, t in anchors.items()},
                       ranges={k: Range(min(9, k), max(9, k), d, 0.1) for k, d in ranges.items()},
                       my_detections={}, their_detections={}, common_views={}, camera=cam)


def test_yaw_search_ranks_sharp_basins_by_their_bottoms_not_by_grid_values() -> None:
    """A position that swings with yaw on a 60 m lever and ranges (sigma 0.1 m) to two anchors:
    anchor A on the bisector of yaws 37 and 100 deg fits both; anchor B, just off it, fits 37
    exactly and misses 100 by 0.59 m (chi-square 35). 100 is a grid yaw, 37 lies between grid
    yaws (cost > 100 there): judged by grid values the wrong basin wins."""
    from uavrel.schemes.lti import _best_yaw

    def on(deg: float, r: float) -> np.ndarray:
        return r * np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg)), 0.0])

    anchors = {2: on(68.5, 130.0), 3: on(68.8, 90.0)}
    me = on(37.0, 60.0)
    ctx = _yaw_ctx({k: float(np.linalg.norm(me - a)) for k, a in anchors.items()}, anchors)
    lever = np.array([60.0, 0.0, 0.0])
    pose, determined = _best_yaw(ctx, lambda R: R @ lever)
    yaw = np.degrees(np.arctan2(pose.R[1, 0], pose.R[0, 0]))
    assert abs(yaw - 37.0) < 0.05 and determined


def test_yaw_search_calls_a_flat_cost_ambiguous() -> None:
    """One range to one anchor from a yaw-independent position: every yaw fits; not determined."""
    from uavrel.schemes.lti import _best_yaw
    t = np.array([50.0, 0.0, 0.0])
    ctx = _yaw_ctx({2: 50.0}, {2: np.zeros(3)})
    _, determined = _best_yaw(ctx, lambda R: t)
    assert not determined


def test_common_view_to_a_position_only_neighbour_pins_the_yaw() -> None:
    """Seen by a trusted UAV (position known, yaw free) with a common view to a neighbour whose
    position is trusted but whose rotation is not: the edge's direction fixes my yaw."""
    from uavrel.graph.measurements import CommonView
    from uavrel.lie import rot_z
    from uavrel.schemes.lti import InitContext, _best_yaw
    cam = camera_of(parse_scenario({}))
    yaw = np.radians(-63.0)
    me, other = np.array([10.0, 5.0, 0.0]), np.array([60.0, 40.0, 3.0])
    R_me, R_other = rot_z(yaw), rot_z(np.radians(140.0))
    d = float(np.linalg.norm(other - me))
    for i, j in ((9, 4), (4, 9)):     # I am the edge's i end, then its j end
        Ri, ti, Rj, tj = (R_me, me, R_other, other) if i == 9 else (R_other, other, R_me, me)
        e = CommonView(i, j, Ri.T @ Rj, Ri.T @ (tj - ti) / d, d, np.radians(0.3), np.radians(0.5), 0.1, 80)
        ctx = InitContext(me=9, poses={4: Pose(np.eye(3), other)}, ranges={4: Range(4, 9, d, 0.1)},
                          my_detections={}, their_detections={}, common_views={4: e}, camera=cam,
                          rot_ok=frozenset())               # 4's rotation is not to be used
        pose, determined = _best_yaw(ctx, lambda R: me)
        assert determined and geodesic_deg(pose.R, R_me) < 0.05, (i, j)


def test_rotate_about_keeps_the_pivot_and_the_frame_rigid() -> None:
    from uavrel.schemes.lti import rotate_about
    p = np.array([10.0, -5.0, 100.0])
    a = Pose(R_from_ypr(0.3, 0.02, -0.01), np.array([40.0, 20.0, 110.0]))
    b = Pose(R_from_ypr(-0.7, 0.0, 0.03), np.array([-30.0, 60.0, 95.0]))
    ra, rb = rotate_about(a, p, 0.8), rotate_about(b, p, 0.8)
    assert np.allclose(rotate_about(Pose(np.eye(3), p), p, 0.8).t, p)
    rel, rel_r = a.inverse().compose(b), ra.inverse().compose(rb)     # relative poses unchanged
    assert np.allclose(rel.t, rel_r.t) and np.allclose(rel.R, rel_r.R)
    assert np.isclose(ra.t[2], a.t[2])                                 # a turn about the vertical
