"""Own-motion odometry (``sensors.odometry``): each UAV's displacement between two periods.

What a UAV's visual-inertial odometry or IMU preintegration gives it over one period: its own
motion from period k-1 to k in its body frame of period k-1, ``D_i = T_i(k-1)^-1 T_i(k)``
(world-frame truth), with zero-mean Gaussian noise on each position axis (``sigma_m``) and on
the rotation (``sigma_deg``, a right perturbation), seeded per UAV and period. It is relative
to the UAV's own past, not to the swarm, so it cannot place a UAV; what it gives an online
estimator is the motion between periods (uavrel/schemes/online.py): the estimate ``X_i`` in
UAV 1's body frame moves to ``D_1^-1 X_i D_i``, which needs UAV 1's own displacement ``D_1``
as well (relayed in the Init_cmds, uavrel/schemes/messages.py).
"""

from __future__ import annotations

import numpy as np

from uavrel.lie import Pose, so3_exp
from uavrel.rng import rng_for
from uavrel.scenario import OdometryConfig


def odometry(cfg: OdometryConfig, seed: int, period: int, uav: int, before: Pose, after: Pose) -> Pose:
    """``uav``'s measured displacement from ``before`` (its true pose in period - 1) to ``after``
    (period), in its body frame of period - 1 (noise keyed by seed, period and UAV)."""
    true = before.inverse().compose(after)
    rng = rng_for(seed, "odometry", period, uav)
    dt = rng.normal(0.0, cfg.sigma_m, 3)
    dr = rng.normal(0.0, np.radians(cfg.sigma_deg), 3)
    return Pose(true.R @ so3_exp(dr), true.t + dt)
