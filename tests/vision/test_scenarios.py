"""Rendered scenarios end to end: the shipped files load, a small rendered swarm builds
verified common-view edges, and --save-images writes (or, for synthetic, skips) pictures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from uavrel.cli import app
from uavrel.inspect_images import save_images
from uavrel.lie import so3_log
from uavrel.scenario import load_scenario
from uavrel.sensors.suite import SensorSuite

SCEN = Path(__file__).resolve().parents[2] / "scenarios"
#: A small scene (fast to build) and three UAVs in a line along the common heading, 40 m apart.
SMALL = [
    "n_uavs=3", "formation.kind=line", "formation.spacing_m=40", "formation.jitter_m=3",
    "sensors.common_view.rendered.scene_size_m=512", "sensors.common_view.rendered.detail_period_m=128",
    "sensors.common_view.rendered.towns_per_km2=8", "sensors.common_view.rendered.far_m=600",
]


@pytest.mark.parametrize("name", ["quickstart", "paper-5", "paper-10", "paper-20", "paper-100", "sparse-20", "sparse-100"])
def test_shipped_rendered_scenarios_load(name: str) -> None:
    s = load_scenario(SCEN / f"{name}.yaml")
    assert s.sensors.common_view.front_end == "rendered"
    assert s.sensors.common_view.n_features == 1000


@pytest.fixture(scope="module")
def small_suite() -> SensorSuite:
    return SensorSuite(load_scenario(SCEN / "quickstart.yaml", SMALL))


def test_small_rendered_swarm_builds_true_common_view_edges(small_suite: SensorSuite) -> None:
    ms, own = small_suite.all_measurements()
    assert all(len(o.features) > 500 for o in own.values())
    assert len(ms.common_views) >= 1
    poses = small_suite.world.poses(0)
    for e in ms.common_views:
        R_true = poses[e.i].R.T @ poses[e.j].R
        assert np.degrees(np.linalg.norm(so3_log(R_true.T @ e.R_ij))) < 5.0  # the bad-edge threshold
        d = poses[e.i].R.T @ (poses[e.j].t - poses[e.i].t)
        assert np.degrees(np.arccos(np.clip(d @ e.t_dir_ij / np.linalg.norm(d), -1, 1))) < 10.0
        assert e.inliers >= small_suite.scenario.sensors.common_view.min_matches


def test_save_images_writes_views_and_match_pictures(small_suite: SensorSuite, tmp_path: Path) -> None:
    res = save_images(small_suite.scenario, tmp_path, small_suite)
    ms, _ = small_suite.all_measurements()
    assert res.folder == tmp_path / "report"
    assert sorted(p.name for p in res.views) == [f"view_{i}.png" for i in (1, 2, 3)]
    assert len(res.matches) == len(ms.common_views) >= 1
    assert all(p.stat().st_size > 10_000 for p in res.views + res.matches)


def test_save_images_skips_synthetic_scenarios(tmp_path: Path) -> None:
    s = load_scenario(SCEN / "synthetic-quickstart.yaml", ["n_uavs=3"])
    res = save_images(s, tmp_path)
    assert res.folder is None and not res.views and "synthetic" in res.note
    assert not (tmp_path / "report").exists()


def test_sim_save_images_flag_on_a_synthetic_scenario(tmp_path: Path) -> None:
    r = CliRunner().invoke(app, ["sim", str(SCEN / "synthetic-quickstart.yaml"), "--set", "n_uavs=4", "--save-images", "-q",
                                 "--out", str(tmp_path / "run")])
    assert "synthetic front end; there are no images to save" in r.output, r.output
    assert not (tmp_path / "run" / "report" / "view_1.png").exists()
