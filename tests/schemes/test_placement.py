"""One UAV's side of LTI (schemes/placement.py) on hand-built neighbours: when it places itself,
from whom, with what trust and layer, and the one Init_cmd it sends."""

from __future__ import annotations

import numpy as np

from uavrel.graph.measurements import CommonView, Detection, Range
from uavrel.lie import Pose, R_from_ypr, geodesic_deg
from uavrel.scenario import parse_scenario
from uavrel.schemes.messages import TRUST_FULL, TRUST_NONE, TRUST_POSITION, InitCmd
from uavrel.schemes.nodestate import Estimate, Neighbourhood, NodeConfig
from uavrel.schemes.placement import Placement, Resort
from uavrel.sensors.suite import camera_of

CAM = camera_of(parse_scenario({"n_uavs": 3, "sensors": {"camera": {"fx": 300, "fy": 300, "pitch_down_deg": 0}}}))
# 2 faces UAV 1 (straight ahead along -x); 3 faces 2 (along -y)
T = {1: Pose.identity(), 2: Pose(R_from_ypr(np.pi, 0, 0), np.array([60.0, 0.0, 0.0])),
     3: Pose(R_from_ypr(-np.pi / 2, 0, 0), np.array([60.0, 60.0, 0.0]))}


def _range(a: int, b: int) -> Range:
    return Range(min(a, b), max(a, b), float(np.linalg.norm(T[a].t - T[b].t)), 0.1)


def _det(a: int, b: int) -> Detection:
    """UAV a's detection of UAV b, exact."""
    uv = CAM.project(CAM.world_to_camera(T[a], T[b].t))[0]
    assert CAM.in_image(uv)[0], (a, b)
    return Detection(a, b, (float(uv[0]), float(uv[1])), 1.0)


def _placement(uav: int, ranges: list[Range], dets: list[Detection], cfg: NodeConfig | None = None,
               cv=lambda *a: None) -> Placement:
    cfg = cfg or NodeConfig()
    nbhd = Neighbourhood(uav, ranges, dets, None, CAM, cv, cfg.members)
    return Placement(uav, cfg, nbhd, Estimate(None, stopped=False))


def _init(j: int, layer: int, ranges=(), dets=(), trust: int = TRUST_FULL) -> InitCmd:
    return InitCmd(j, T[j], layer, tuple(ranges), tuple(dets), None, trust)


def test_layer_counts_hops_over_measurement_links_before_radio_ones() -> None:
    p = _placement(2, [_range(2, 3)], [])
    p.absorb(_init(1, 1))                      # heard over the radio, no measurement with UAV 1
    assert p.layer == 2
    p.absorb(_init(3, 3, ranges=[_range(2, 3)]))
    assert p.layer == 4                        # a ranged sender counts before any radio-only one
    p.absorb(_init(3, 1))                      # only the first Init_cmd of a UAV counts
    assert p.layer == 4 and p.nbhd.heard[3].layer == 3


def test_seen_with_an_ambiguous_yaw_is_placed_by_position_only_when_forced() -> None:
    """UAV 1 detects UAV 2 (range known): the position is pinned, the yaw is not. The node waits in
    LTI proper, takes its best yaw when forced, and counts as POSITION: a member by default, not
    with members=full (then it keeps LTI's placement and stops)."""
    for members, member in (("position", True), ("full", False)):
        p = _placement(2, [_range(1, 2)], [], NodeConfig(members=members))
        p.absorb(_init(1, 1, ranges=[_range(1, 2)], dets=[_det(1, 2)]))
        p.end_lti_phase(Resort.WAIT)
        assert not p.initialised and p.announce() is None
        p.end_lti_phase(Resort.BEST_YAW)
        assert p.initialised and p.trust == TRUST_POSITION and p.init_method == "seen_by-yaw-guess"
        assert np.linalg.norm(p.est.pose.t - T[2].t) < 0.5
        assert p.member is member and p.est.stopped is not member and not p.guess


def test_one_init_cmd_that_tells_the_placement() -> None:
    p = _placement(2, [_range(2, 3), _range(1, 2)], [_det(2, 1)])
    p.est.pose, p.layer = T[2], 2
    msg = p.announce()
    assert msg.src == 2 and msg.layer == 2 and msg.trust == TRUST_FULL and msg.frame is None
    assert msg.ranges == (_range(1, 2), _range(2, 3)) and msg.detections == (_det(2, 1),)
    assert p.init_pose is T[2] and p.announced_member and p.announce() is None


def test_a_forced_guess_is_resolved_late_when_lti_closes() -> None:
    """UAV 2 sees UAV 1 and nothing else: forced, its yaw is a guess (NONE). UAV 3's Init_cmd (it
    detects 2) comes after 2's went out; when LTI closes, 2 retries, now with its yaw pinned, and
    iterates without its neighbours knowing it as a member (``late``)."""
    p = _placement(2, [_range(1, 2), _range(2, 3)], [_det(2, 1)])
    p.absorb(_init(1, 1, ranges=[_range(1, 2)]))
    p.end_lti_phase(Resort.WAIT)
    assert not p.initialised
    p.end_lti_phase(Resort.BEST_YAW)
    assert p.trust == TRUST_NONE and p.init_method == "sees-yaw-guess" and p.est.stopped and p.guess
    assert p.announce().trust == TRUST_NONE
    p.absorb(_init(3, 2, ranges=[_range(2, 3)], dets=[_det(3, 2)]))
    p.close()
    assert p.trust == TRUST_FULL and p.init_method == "sees-yaw-guess>late-seen_by"
    assert not p.est.stopped and p.late and not p.announced_member
    assert np.linalg.norm(p.est.pose.t - T[2].t) < 0.5 and geodesic_deg(p.est.pose.R, T[2].R) < 1.0


def test_lti_refine_off_keeps_the_single_edge_placement() -> None:
    """Two anchors pin UAV 2 (a common view with 1, ranges to both); 3's state is 4 m off, so the
    refinement (which solves against both) moves the placement, the paper's does not."""
    d12 = _range(1, 2).d_m
    e = CommonView(1, 2, T[1].R.T @ T[2].R, T[1].R.T @ (T[2].t - T[1].t) / d12, d12, 0.01, 0.01, 0.1, 100)
    off3 = Pose(T[3].R, T[3].t + np.array([0.0, 4.0, 0.0]))
    poses = {}
    for refine in (True, False):
        p = _placement(2, [_range(1, 2), _range(2, 3)], [], NodeConfig(lti_refine=refine),
                       cv=lambda i, fi, j, fj, d: e if j == 1 else None)
        p.absorb(InitCmd(3, off3, 2, (_range(2, 3),), (), None))
        p.absorb(_init(1, 1, ranges=[_range(1, 2)]))
        p.end_lti_phase(Resort.WAIT)
        assert p.init_method == "common_view"
        poses[refine] = p.est.pose
    assert np.allclose(poses[False].t, T[2].t, atol=1e-9)          # eq. 10 from UAV 1's edge alone
    assert np.linalg.norm(poses[True].t - T[2].t) > 1e-3
