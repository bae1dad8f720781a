from __future__ import annotations

import numpy as np

from uavrel.camera import Camera, mounting
from uavrel.lie import Pose, R_from_ypr, geodesic_deg
from uavrel.scenario import parse_scenario
from uavrel.sensors.commonview import body_edge
from uavrel.sensors.detection import detections_of
from uavrel.sensors.suite import SensorSuite
from uavrel.sensors.uwb import measure_range, ranges_of
from uavrel.vision.verify import RelPoseCam

BASE = {"n_uavs": 8, "formation": {"box_m": [200, 200], "heading_spread_deg": 180},
        "sensors": {"camera": {"fx": 300, "fy": 300, "pitch_down_deg": 10}}}


def test_uwb_is_symmetric_seeded_and_range_limited() -> None:
    s = parse_scenario(BASE)
    a = measure_range(s.sensors.uwb, 1, 0, 2, 5, 50.0)
    b = measure_range(s.sensors.uwb, 1, 0, 5, 2, 50.0)
    assert a == b and (a.i, a.j) == (2, 5) and a.d_m != 50.0
    assert measure_range(s.sensors.uwb, 1, 0, 2, 5, 100.5) is None
    noise = [measure_range(s.sensors.uwb, 1, k, 1, 2, 50.0).d_m - 50.0 for k in range(400)]
    assert abs(np.std(noise) - s.sensors.uwb.sigma_m) < 0.02
    pos = {1: np.zeros(3), 2: np.array([30.0, 0, 0]), 3: np.array([300.0, 0, 0])}
    assert [r.j for r in ranges_of(s.sensors.uwb, 1, 0, 1, pos)] == [2]


def test_uwb_partners_poll_the_nearest_and_stay_symmetric() -> None:
    s = parse_scenario({**BASE, "sensors": {**BASE["sensors"], "uwb": {"partners": 2}}})
    # a line at 10 m steps and a straggler at 95 m: each UAV polls its two nearest, and is ranged by
    pos = {i: np.array([10.0 * (i - 1), 0.0, 0.0]) for i in range(1, 6)}
    pos[5] = np.array([95.0, 0.0, 0.0])
    got = {i: sorted(r.j if r.i == i else r.i for r in ranges_of(s.sensors.uwb, 1, 0, i, pos)) for i in pos}
    # whoever polls it (3 polls 2 and 4, and 1, 2, 4, 5 poll 3)
    assert got[1] == [2, 3] and got[3] == [1, 2, 4, 5] and got[5] == [3, 4]
    assert all(i in got[j] for i in got for j in got[i])                       # symmetric
    everyone = parse_scenario(BASE).sensors.uwb
    assert len(ranges_of(everyone, 1, 0, 1, pos)) == 4 > len(got[1])


def test_detection_projects_the_centre_into_the_image() -> None:
    s = parse_scenario({**BASE, "sensors": {**BASE["sensors"], "detection": {"miss_rate": 0.0, "sigma_px": 1e-6}}})
    cam = SensorSuite(s).camera
    poses = {1: Pose(np.eye(3), np.zeros(3)), 2: Pose(np.eye(3), np.array([40.0, 5.0, 2.0])),
             3: Pose(np.eye(3), np.array([-40.0, 0.0, 0.0]))}
    dets = detections_of(s.sensors.detection, cam, 1, 0, 1, poses)
    assert [d.j for d in dets] == [2]                     # 3 is behind the camera
    u_pred = cam.project(cam.world_to_camera(poses[1], poses[2].t))[0]
    assert np.allclose(dets[0].u_px, u_pred, atol=1e-3)
    assert dets[0].u_px[0] < cam.cx                        # left in the body frame -> left in the image


def test_body_edge_restores_scale_with_camera_offset() -> None:
    cam = Camera(300, 300, 480, 270, 960, 540, mounting(10.0, 0.0, (0.3, 0.1, -0.05)))
    Ti = Pose(R_from_ypr(0.3, 0.02, -0.01), np.array([1.0, 2.0, 50.0]))
    Tj = Pose(R_from_ypr(0.6, -0.01, 0.02), np.array([60.0, 30.0, 58.0]))
    Tci, Tcj = Ti.compose(cam.T_bc), Tj.compose(cam.T_bc)
    rel_c = Tci.inverse().compose(Tcj)
    rel = RelPoseCam(rel_c.R, rel_c.t / np.linalg.norm(rel_c.t), 100, 100, "E")
    d = float(np.linalg.norm(Tj.t - Ti.t))
    R_ij, t_dir = body_edge(rel, cam, d)
    assert geodesic_deg(R_ij, Ti.R.T @ Tj.R) < 1e-9
    assert np.allclose(d * Ti.R @ t_dir, Tj.t - Ti.t, atol=1e-9)


def test_synthetic_common_view_is_deterministic_and_accurate() -> None:
    s = parse_scenario(BASE)
    a, b = SensorSuite(s), SensorSuite(s)
    ms_a, own_a = a.all_measurements()
    ms_b, _ = b.all_measurements()
    assert ms_a.to_dict() == ms_b.to_dict()
    assert len(ms_a.common_views) > 0
    truth = a.world.poses()
    errs = [geodesic_deg(e.R_ij, truth[e.i].R.T @ truth[e.j].R) for e in ms_a.common_views]
    assert np.median(errs) < 2.0
    e = ms_a.common_views[0]
    # the same edge from the other side's point of view, and from decoded copies of the features
    from uavrel.vision.codec import decode_features, encode_features
    fi = decode_features(encode_features(own_a[e.i].features))
    fj = decode_features(encode_features(own_a[e.j].features))
    e2 = b.common_view(e.j, fj, e.i, fi, e.d_m)
    assert e2 is not None and np.allclose(e2.R_ij, e.R_ij) and np.allclose(e2.t_dir_ij, e.t_dir_ij)
