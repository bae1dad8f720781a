"""UWB ranging (eq. 1): symmetric ranges with Gaussian noise within the ranging limit."""

from __future__ import annotations

import numpy as np

from uavrel.graph.measurements import Range
from uavrel.rng import rng_for
from uavrel.scenario import UwbConfig


def measure_range(cfg: UwbConfig, seed: int, period: int, i: int, j: int, true_d_m: float) -> Range | None:
    """The range between i and j, the same at both ends (noise keyed by the unordered pair)."""
    if not cfg.enabled or true_d_m > cfg.range_m:
        return None
    a, b = min(i, j), max(i, j)
    noise = rng_for(seed, "uwb", period, a, b).normal(0.0, cfg.sigma_m)
    return Range(a, b, float(max(0.0, true_d_m + noise)), cfg.sigma_m)


def ranges_of(cfg: UwbConfig, seed: int, period: int, uav: int, positions: dict[int, np.ndarray]) -> list[Range]:
    """Every range UAV ``uav`` measures."""
    out = []
    for j, p in positions.items():
        if j == uav:
            continue
        r = measure_range(cfg, seed, period, uav, j, float(np.linalg.norm(positions[uav] - p)))
        if r is not None:
            out.append(r)
    return out
