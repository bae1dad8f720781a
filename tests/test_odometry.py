"""Own-motion odometry (uavrel/sensors/odometry.py, ``sensors.odometry``) and what it predicts."""

from __future__ import annotations

import numpy as np
import pytest

from uavrel.lie import geodesic_deg
from uavrel.scenario import ScenarioError, parse_scenario
from uavrel.schemes.online import into_root_frame, predict
from uavrel.sensors.suite import SensorSuite

FLIGHT = {"n_uavs": 5, "motion": {"model": "flight", "periods": 3, "period_s": 1.0, "velocity_mps": [5.0, 0.0, 0.0],
                                  "turn_rate_deg_s": 2.0, "sigma_m": 1.0, "yaw_sigma_deg": 2.0}}


def _suite(**odo) -> SensorSuite:
    return SensorSuite(parse_scenario({**FLIGHT, "sensors": {"odometry": {"enabled": True, **odo}}}))


def test_noiseless_odometry_moves_each_estimate_onto_the_next_periods_truth() -> None:
    suite = _suite(sigma_m=0.0, sigma_deg=0.0)
    X0, X1 = suite.world.poses_uav1(1), suite.world.poses_uav1(2)
    D1 = suite.own(1, 2).odometry
    for i in range(2, 6):
        got = into_root_frame(predict([X0[i]], "odometry", suite.own(i, 2).odometry), D1)
        assert np.linalg.norm(got.t - X1[i].t) < 1e-9 and geodesic_deg(got.R, X1[i].R) < 1e-9
    assert suite.own(3, 0).odometry is None        # nothing before the first period


def test_odometry_noise_is_seeded_per_uav_and_period_with_the_stated_sigma() -> None:
    a, b, exact = _suite(sigma_m=0.05, sigma_deg=0.1), _suite(sigma_m=0.05, sigma_deg=0.1), _suite(sigma_m=0.0, sigma_deg=0.0)
    assert np.array_equal(a.own(2, 1).odometry.t, b.own(2, 1).odometry.t)
    errs = np.array([a.own(i, p).odometry.t - exact.own(i, p).odometry.t for i in range(1, 6) for p in (1, 2)])
    assert 0.0 < np.abs(errs).max() < 0.3 and not np.allclose(errs[0], errs[1])
    assert SensorSuite(parse_scenario(FLIGHT)).own(2, 1).odometry is None     # off by default


def test_predicting_by_odometry_needs_the_sensor_and_reanchoring() -> None:
    with pytest.raises(ScenarioError, match="odometry"):
        parse_scenario({**FLIGHT, "motion": {**FLIGHT["motion"], "predict": "odometry"}})
    with pytest.raises(ScenarioError, match="reanchor"):
        parse_scenario({**FLIGHT, "motion": {**FLIGHT["motion"], "predict": "odometry", "carry": "estimate"},
                        "sensors": {"odometry": {"enabled": True}}})
    with pytest.raises(ScenarioError, match="prior_sigma_deg"):
        parse_scenario({**FLIGHT, "motion": {**FLIGHT["motion"], "prior_sigma_m": 0.3}})
