"""Shared fixtures: a small scene (fast to build) and a camera like the scenarios'."""

from __future__ import annotations

import pytest

from uavrel.camera import Camera, mounting
from uavrel.vision.config import RenderedConfig
from uavrel.vision.rendered import RenderedFrontEnd

SMALL = dict(scene_size_m=512.0, detail_period_m=128.0, towns_per_km2=8.0, scattered_buildings_per_km2=40.0)


@pytest.fixture(scope="session")
def small_config() -> RenderedConfig:
    return RenderedConfig(**SMALL)


@pytest.fixture(scope="session")
def camera() -> Camera:
    return Camera(480.0, 480.0, 480.0, 270.0, 960, 540, mounting(30.0))


@pytest.fixture(scope="session")
def front_end(small_config: RenderedConfig, camera: Camera) -> RenderedFrontEnd:
    return RenderedFrontEnd(camera, small_config, seed=3)
