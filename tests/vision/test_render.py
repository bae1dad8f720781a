"""Renderer geometry: known 3-D points land on the predicted pixels with the right depth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavrel.camera import Camera, mounting
from uavrel.lie import Pose, R_from_ypr
from uavrel.vision.render import Renderer
from uavrel.vision.rendered import scene_for
from uavrel.vision.scene import Boxes


def _one_box_scene(cfg, centre_xy, half, z_top):
    scene = scene_for(cfg, 3)
    zb = float(scene.terrain_height(np.array([centre_xy[0]]), np.array([centre_xy[1]]))[0]) - 1.0
    boxes = Boxes(np.array([centre_xy], float), np.array([half], float), np.zeros(1), np.array([zb]),
                  np.array([z_top]), np.full((1, 5, 2), 300.0))
    return dataclasses.replace(scene, boxes=boxes)


def test_ground_pixels_lie_on_the_terrain(small_config, camera) -> None:
    scene = scene_for(small_config, 3)
    r = Renderer(scene, camera, small_config)
    scene = dataclasses.replace(scene, boxes=Boxes(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0),
                                                   np.zeros(0), np.zeros((0, 5, 2))))
    r = Renderer(scene, camera, small_config)
    T = Pose(R_from_ypr(0.4, 0.02, -0.01), np.array([30.0, -20.0, 45.0]))
    img, depth = r.render(T)
    assert img.shape == (540, 960) and img.dtype == np.uint8
    rng = np.random.default_rng(0)
    vv, uu = rng.integers(300, 540, 200), rng.integers(0, 960, 200)
    z = depth[vv, uu]
    assert np.isfinite(z).all()
    p_c = np.column_stack([(uu - camera.cx) / camera.fx * z, (vv - camera.cy) / camera.fy * z, z])
    p_w = T.compose(camera.T_bc).apply(p_c)
    h = scene.terrain_height(p_w[:, 0], p_w[:, 1])
    assert np.max(np.abs(p_w[:, 2] - h)) < 0.05 + 0.002 * np.max(z)
    # The sky (rays above the horizon) has no depth.
    assert not np.isfinite(depth[0]).any()


def test_box_roof_centre_projects_to_predicted_pixel(small_config) -> None:
    cam = Camera(500.0, 500.0, 480.0, 270.0, 960, 540, mounting(90.0))  # looking straight down
    scene = _one_box_scene(small_config, (12.0, -7.0), (6.0, 4.0), 12.0)
    r = Renderer(scene, cam, small_config)
    T = Pose(R_from_ypr(0.3, 0.0, 0.0), np.array([0.0, 0.0, 60.0]))
    img, depth = r.render(T)
    for corner in ([12.0, -7.0, 12.0], [12.0 + 5.0, -7.0 + 3.0, 12.0]):  # centre, a point inside the roof
        p_c = cam.world_to_camera(T, np.array(corner))
        u, v = cam.project(p_c)[0]
        assert depth[int(round(v)), int(round(u))] == pytest.approx(p_c[2], rel=0.01)
    # Just outside the roof the depth jumps to the ground's (occlusion boundary in the right place).
    p_c = cam.world_to_camera(T, np.array([12.0 - 8.0, -7.0, 5.0]))  # its ray passes west of the box
    u, v = cam.project(p_c)[0]
    assert depth[int(round(v)), int(round(u))] > 60.0 - small_config.terrain_amplitude_m - 0.5


def test_near_plane_clipping_camera_next_to_a_wall(small_config) -> None:
    """A box face crossing the near plane is clipped, not projected through the camera."""
    cam = Camera(480.0, 480.0, 480.0, 270.0, 960, 540, mounting(0.0))
    scene = _one_box_scene(small_config, (0.0, 0.0), (10.0, 10.0), 30.0)
    r = Renderer(scene, cam, small_config)
    T = Pose(np.eye(3), np.array([-11.0, 0.0, 15.0]))  # 1 m in front of the west wall, looking at it
    img, depth = r.render(T)
    assert np.isfinite(depth).all()
    assert np.nanmin(depth) >= small_config.near_m
    assert np.median(depth) == pytest.approx(1.0, rel=0.05)


def test_rendering_is_deterministic(front_end) -> None:
    T = Pose(R_from_ypr(1.0, 0.0, 0.0), np.array([5.0, 5.0, 50.0]))
    a = front_end.render(4, T, 2)
    b = front_end.render(4, T, 2)
    assert np.array_equal(a, b)
    fa, fb = front_end.features(4, T, 2), front_end.features(4, T, 2)
    assert np.array_equal(fa.keypoints_px, fb.keypoints_px) and np.array_equal(fa.descriptors, fb.descriptors)
    assert len(fa) > 0.8 * front_end.extractor.n_features


def test_batched_small_faces_match_drawing_every_face_alone(small_config, camera, monkeypatch) -> None:
    """The vectorised z-buffer of small faces (and painter's order of tiny ones) gives the image of
    z-buffering every face one by one, up to pixels two tiny faces share."""
    import uavrel.vision.render as render_mod

    scene = scene_for(small_config, 3)
    T = Pose(R_from_ypr(0.9, 0.0, 0.0), np.array([-60.0, 40.0, 70.0]))
    img, depth = Renderer(scene, camera, small_config).render(T)
    monkeypatch.setattr(render_mod, "_SMALL_FACE_PX", 0)
    monkeypatch.setattr(render_mod, "_TINY_FACE_PX", 0)
    img1, depth1 = Renderer(scene, camera, small_config).render(T)
    assert np.array_equal(np.isfinite(depth1), np.isfinite(depth))
    fin = np.isfinite(depth)
    # 1/z of a face is one weighted sum either way, in float64 (batched) or float32 (one by one).
    assert np.mean(np.abs(depth1[fin] - depth[fin]) > 1e-5 * depth[fin]) < 1e-3
    assert np.mean(np.abs(img1.astype(int) - img.astype(int)) > 2) < 5e-3
