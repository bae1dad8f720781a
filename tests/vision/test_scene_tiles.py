"""The tiled scene: an agent that paints only its own view's tiles renders bit-identically to a
process that holds every tile (the simulator), and a tile is a pure function of (seed, level, index)."""

from __future__ import annotations

import numpy as np

from uavrel.lie import Pose, R_from_ypr
from uavrel.vision.rendered import RenderedFrontEnd
from uavrel.vision.scene import build_scene

POSE = Pose(R_from_ypr(0.6, 0.02, -0.01), np.array([20.0, -35.0, 60.0]))


def _paint_everything(scene) -> None:
    for ts in (scene.ground, scene.detail):
        for level in range(ts.n_levels):
            T = ts.tiles_per_side(level)
            for i in range(T):
                for j in range(T):
                    ts.tile(level, i, j)


def test_view_restricted_scene_renders_the_same_image_as_the_full_scene(small_config, camera) -> None:
    full = build_scene(small_config, 5)
    _paint_everything(full)
    own = build_scene(small_config, 5)
    fe_full = RenderedFrontEnd(camera, small_config, 5, scene=full)
    fe_own = RenderedFrontEnd(camera, small_config, 5, scene=own)
    img_own, depth_own = fe_own.render(3, POSE, 7, with_depth=True)
    img_full, depth_full = fe_full.render(3, POSE, 7, with_depth=True)
    assert np.array_equal(img_own, img_full)
    assert np.array_equal(depth_own, depth_full)
    # The agent really held only part of the scene.
    assert len(own.ground.tiles) < 0.8 * len(full.ground.tiles)
    # Other views painted in between (as the simulator does for every UAV) change nothing.
    for k in range(4):
        fe_own.render(k, Pose(R_from_ypr(0.5 * k, 0.0, 0.0), np.array([150.0 * k - 200.0, 90.0, 80.0])), 7)
    assert np.array_equal(fe_own.render(3, POSE, 7), img_full)


def test_tiles_are_pure_functions_of_seed_level_and_index(small_config) -> None:
    a, b = build_scene(small_config, 5), build_scene(small_config, 5)
    b.ground.tile(1, 2, 3)  # a different paint order
    for key in ((0, 1, 1), (1, 2, 3), (3, 0, 0)):
        assert np.array_equal(a.ground.tile(*key), b.ground.tile(*key))
    c = build_scene(small_config, 6)
    assert not np.array_equal(a.ground.tile(0, 1, 1), c.ground.tile(0, 1, 1))


def test_paint_tiles_paints_exactly_what_the_render_needs(small_config, camera) -> None:
    scene = build_scene(small_config, 5)
    fe = RenderedFrontEnd(camera, small_config, 5, scene=scene)
    assert fe.renderer.paint_tiles(POSE) > 0
    held = set(scene.ground.tiles) | {("d",) + k for k in scene.detail.tiles}
    fe.render(3, POSE, 7)
    assert set(scene.ground.tiles) | {("d",) + k for k in scene.detail.tiles} == held
    assert fe.renderer.paint_tiles(POSE) == 0
