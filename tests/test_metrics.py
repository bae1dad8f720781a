from __future__ import annotations

import numpy as np

from uavrel.lie import Pose, R_from_ypr
from uavrel.metrics import accuracy


def test_eq15_wraps_angle_differences() -> None:
    truth = {1: Pose(R_from_ypr(np.radians(179.0), 0, 0), np.zeros(3))}
    est = {1: Pose(R_from_ypr(np.radians(-179.0), 0, 0), np.array([3.0, 4.0, 0.0]))}
    a = accuracy(est, truth)
    assert np.isclose(a.rmse_r_deg, 2.0) and np.isclose(a.rmse_r_geodesic_deg, 2.0) and np.isclose(a.rmse_t_m, 5.0)


def test_rmse_over_a_subset() -> None:
    truth = {i: Pose.identity() for i in (1, 2, 3)}
    est = {1: Pose.identity(), 2: Pose(np.eye(3), np.array([1.0, 0, 0])), 3: Pose(np.eye(3), np.array([0, 0, 10.0]))}
    assert np.isclose(accuracy(est, truth, [1, 2]).rmse_t_m, np.sqrt(0.5))
    assert accuracy(est, truth).n == 3
