"""Per-type sensor dropout and the enabled flags: seeded, symmetric where the measurement is, and
honoured end to end (uavrel/sensors/uwb.py, detection.py, suite.py; estimation.drop_edges)."""

from __future__ import annotations

import numpy as np
import pytest

from uavrel.experiment import Config, Experiment
from uavrel.lie import Pose
from uavrel.scenario import load_scenario, parse_scenario
from uavrel.schemes.assembly import detection_loss, node_config
from uavrel.sensors.detection import detections_of
from uavrel.sensors.suite import SensorSuite
from uavrel.sensors.uwb import measure_range
from swarm_helpers import SCENARIOS

BASE = {"n_uavs": 8, "formation": {"box_m": [200, 200], "heading_spread_deg": 180},
        "sensors": {"camera": {"fx": 300, "fy": 300, "pitch_down_deg": 10}}}
SYNTH = SCENARIOS / "synthetic-quickstart.yaml"


def _with(section: str, **kw) -> dict:
    return {**BASE, "sensors": {**BASE["sensors"], section: kw}}


def test_uwb_dropout_is_seeded_symmetric_and_keeps_the_noise_of_the_kept_ranges() -> None:
    keep = parse_scenario(BASE).sensors.uwb
    drop = parse_scenario(_with("uwb", dropout=0.3)).sensors.uwb
    got = {(p, i, j): measure_range(drop, 4, p, i, j, 50.0) for p in range(40) for i in range(1, 6) for j in range(i + 1, 7)}
    lost = [k for k, r in got.items() if r is None]
    assert 0.22 < len(lost) / len(got) < 0.38
    for (p, i, j), r in got.items():
        assert r == measure_range(drop, 4, p, j, i, 50.0)                 # both ends agree
        assert r == measure_range(drop, 4, p, i, j, 50.0)                 # deterministic
        if r is not None:
            assert r == measure_range(keep, 4, p, i, j, 50.0)             # own stream: same noise
    other = {k for k in got if measure_range(drop, 5, *k, 50.0) is None}
    assert other != set(lost)                                             # the seed decides


def test_detection_dropout_removes_a_seeded_subset_on_top_of_misses() -> None:
    s0 = parse_scenario(_with("detection", miss_rate=0.0))
    s1 = parse_scenario(_with("detection", miss_rate=0.0, dropout=0.5))
    cam = SensorSuite(s0).camera
    poses = {1: Pose(np.eye(3), np.zeros(3))}
    poses.update({j: Pose(np.eye(3), np.array([30.0 + 2 * j, 3.0 * (j - 10), 0.0])) for j in range(2, 20)})
    full = {(p, d.j): d for p in range(20) for d in detections_of(s0.sensors.detection, cam, 1, p, 1, poses)}
    kept = {(p, d.j): d for p in range(20) for d in detections_of(s1.sensors.detection, cam, 1, p, 1, poses)}
    assert set(kept) < set(full) and 0.35 < len(kept) / len(full) < 0.65
    assert all(kept[k] == full[k] for k in kept)                          # same pixels
    # LTI weighs an absent detection by the chance of missing it: a miss or a dropout
    s2 = parse_scenario(_with("detection", miss_rate=0.1, dropout=0.5))
    assert detection_loss(s2) == pytest.approx(0.55)
    assert node_config(s2).miss_penalty < node_config(parse_scenario(_with("detection", miss_rate=0.1))).miss_penalty


def test_common_view_dropout_loses_a_seeded_subset_of_the_edges_for_everyone() -> None:
    full, _ = SensorSuite(load_scenario(SYNTH)).all_measurements(0)
    s = load_scenario(SYNTH, ["sensors.common_view.dropout=0.5"])
    a, _ = SensorSuite(s).all_measurements(0)
    b, _ = SensorSuite(s).all_measurements(0)
    key = {(e.i, e.j): e for e in full.common_views}
    got = [(e.i, e.j) for e in a.common_views]
    assert got == [(e.i, e.j) for e in b.common_views] and 0 < len(got) < len(key)
    assert all(np.allclose(e.R_ij, key[e.i, e.j].R_ij) for e in a.common_views)
    assert a.ranges == full.ranges and a.detections == full.detections   # the other types untouched
    suite = SensorSuite(load_scenario(SYNTH, ["sensors.common_view.dropout=1.0"]))
    own = {i: suite.own(i) for i in (1, 2)}
    assert suite.common_view(1, own[1].features, 2, own[2].features, 50.0) is None
    assert suite.common_view(2, own[2].features, 1, own[1].features, 50.0) is None


@pytest.mark.parametrize("sensor,edge", [("uwb", "distance"), ("detection", "detection"),
                                         ("common_view", "common_view")])
def test_a_run_without_a_sensor_goes_to_the_end_without_its_edges(sensor: str, edge: str) -> None:
    s = load_scenario(SYNTH, ["n_uavs=6", "estimation.max_rounds=8", f"sensors.{sensor}.enabled=false"])
    exp = Experiment(s)
    ms, _ = exp.suite.all_measurements(0)
    assert ms.counts()[edge] == 0
    for cfg in (Config("centralized", "pbm"), Config("ripple", "pbm")):
        _, summ = exp.run(cfg)
        assert summ["edges"][edge] == 0
        assert summ["sensors"][sensor]["enabled"] is False
        assert summ["n_initialised"] >= 1


def test_drop_edges_keeps_the_measurement_but_no_graph_holds_it() -> None:
    base = ["n_uavs=6", "estimation.max_rounds=8"]
    full = Experiment(load_scenario(SYNTH, base))
    gone = Experiment(load_scenario(SYNTH, [*base, "estimation.drop_edges=[distance]"]))
    ms_full, _ = full.suite.all_measurements(0)
    ms_gone, _ = gone.suite.all_measurements(0)
    assert ms_gone.counts() == ms_full.counts() and ms_full.counts()["distance"] > 0   # still measured
    _, a = full.run(Config("ripple", "pbm"))
    _, b = gone.run(Config("ripple", "pbm"))
    assert a["edges"]["distance"] > 0 and b["edges"]["distance"] == 0
    assert b["edges"]["common_view"] > 0          # common views keep their UWB scale (off, UWB has none)
    assert b["states"] != a["states"]
