"""GNSS fixes (2023 paper, section VI-F): a few UAVs know their position, with zero-mean Gaussian noise.

Which UAVs (:func:`gnss_uavs`): the first ``n_uavs`` of one seeded permutation of UAVs 2..N, so a
larger count adds UAVs to a smaller one's set and an experiment over k compares nested sets.
UAV 1 is never among them: its body frame is the estimation frame and its pose the identity.

A fix (:func:`gnss_fix`) is the true position in UAV 1's body frame of the period plus
N(0, sigma_m²) on each axis (seeded per UAV and period), which is how the paper's simulation
provides it. The fix is one of the UAV's own measurements (``SensorSuite.own``), so it reaches
the estimator by the same path in both executors; what the estimator does with it is
:func:`uavrel.schemes.placement.Placement` (initial value) and the local graph (prior).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavrel.rng import rng_for
from uavrel.scenario import GnssConfig


@dataclass(frozen=True)
class GnssFix:
    """UAV ``uav``'s GNSS position in UAV 1's body frame and its per-axis noise std."""

    uav: int
    t_m: tuple[float, float, float]
    sigma_m: float

    def to_dict(self) -> dict:
        return {"uav": self.uav, "t_m": list(self.t_m), "sigma_m": self.sigma_m}


def gnss_uavs(cfg: GnssConfig, seed: int, n_uavs: int) -> tuple[int, ...]:
    """The UAVs with a GNSS fix, sorted (the first ``cfg.n_uavs`` of a seeded permutation of 2..N)."""
    if cfg.n_uavs <= 0:
        return ()
    order = rng_for(seed, "gnss_uavs", n_uavs).permutation(np.arange(2, n_uavs + 1))
    return tuple(sorted(int(i) for i in order[: cfg.n_uavs]))


def gnss_fix(cfg: GnssConfig, seed: int, period: int, uav: int, t_true_m: np.ndarray) -> GnssFix:
    """The fix of ``uav`` from its true position in UAV 1's frame (noise keyed by seed, period, UAV)."""
    noise = rng_for(seed, "gnss", period, uav).normal(0.0, cfg.sigma_m, 3)
    t = np.asarray(t_true_m, float) + noise
    return GnssFix(uav, (float(t[0]), float(t[1]), float(t[2])), float(cfg.sigma_m))
