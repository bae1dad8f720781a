"""UWB ranging (eq. 1): symmetric ranges with Gaussian noise within the ranging limit.

Two-way ranging is itself scheduled: every exchange takes air time, so a UAV ranging at the
camera rate polls a few partners rather than everyone in range. With ``uwb.partners = k`` each
UAV polls its k nearest UAVs within ``range_m`` (nearest by true distance: in flight, by the
formation plan or the last estimate) and a pair is ranged when either polls the other, so a
range is still one symmetric measurement known to both ends.
"""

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


def _polled(cfg: UwbConfig, uav: int, positions: dict[int, np.ndarray]) -> set[int]:
    """The partners ``uav`` polls: every UAV within range, or its ``cfg.partners`` nearest (ties by id)."""
    by_distance = sorted((float(np.linalg.norm(positions[uav] - p)), j) for j, p in positions.items() if j != uav)
    in_range = [j for d, j in by_distance if d <= cfg.range_m]
    return set(in_range if cfg.partners == 0 else in_range[: cfg.partners])


def ranging_pairs(cfg: UwbConfig, uav: int, positions: dict[int, np.ndarray]) -> set[int]:
    """Every UAV that ranges with ``uav``: those it polls and those that poll it."""
    mine = _polled(cfg, uav, positions)
    if cfg.partners == 0:
        return mine
    return mine | {j for j in positions if j != uav and j not in mine and uav in _polled(cfg, j, positions)}


def ranges_of(cfg: UwbConfig, seed: int, period: int, uav: int, positions: dict[int, np.ndarray]) -> list[Range]:
    """Every range UAV ``uav`` measures."""
    out = []
    for j in sorted(ranging_pairs(cfg, uav, positions)):
        r = measure_range(cfg, seed, period, uav, j, float(np.linalg.norm(positions[uav] - positions[j])))
        if r is not None:
            out.append(r)
    return out
