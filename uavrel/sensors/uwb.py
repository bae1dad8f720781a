"""UWB ranging (eq. 1): symmetric ranges with Gaussian noise within the ranging limit.

Two-way ranging is itself scheduled: every exchange takes air time, so a UAV ranging at the
camera rate polls a few partners rather than everyone in range. With ``uwb.partners = k`` each
UAV polls its k nearest UAVs within ``range_m`` (nearest by true distance: in flight, by the
formation plan or the last estimate) and a pair is ranged when either polls the other, so a
range is still one symmetric measurement known to both ends. ``uwb.dropout`` loses each range
(both ends at once) with a seeded draw per pair and period.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from uavrel.graph.measurements import Range
from uavrel.rng import rng_for, uniform_for
from uavrel.scenario import UwbConfig


def measure_range(cfg: UwbConfig, seed: int, period: int, i: int, j: int, true_d_m: float) -> Range | None:
    """The range between i and j, the same at both ends (noise and dropout keyed by the unordered
    pair; the dropout draw has its own stream, so a rate never changes the noise of a kept range)."""
    if not cfg.enabled or true_d_m > cfg.range_m:
        return None
    a, b = min(i, j), max(i, j)
    if cfg.dropout > 0.0 and uniform_for(seed, "uwb_dropout", period, a, b) < cfg.dropout:
        return None
    noise = rng_for(seed, "uwb", period, a, b).normal(0.0, cfg.sigma_m)
    return Range(a, b, float(max(0.0, true_d_m + noise)), cfg.sigma_m)


@lru_cache(maxsize=8)
def _partner_table(partners: int, range_m: float, p_bytes: bytes, n: int) -> tuple[frozenset[int], ...]:
    """Per UAV index, the indices it ranges with: those it polls (its ``partners`` nearest within
    range; stable sort, so ties go to the lower index) and those that poll it. Computed once per
    formation: every UAV of a period asks for its own row."""
    p = np.frombuffer(p_bytes).reshape(n, 3)
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    d[d > range_m] = np.inf
    order = np.argsort(d, axis=1, kind="stable")[:, :partners]
    table: list[set[int]] = [set() for _ in range(n)]
    for a in range(n):
        for b in order[a]:
            if np.isfinite(d[a, b]):
                table[a].add(int(b))
                table[int(b)].add(a)
    return tuple(frozenset(t) for t in table)


def ranging_pairs(cfg: UwbConfig, uav: int, positions: dict[int, np.ndarray]) -> set[int]:
    """Every UAV that ranges with ``uav``: every UAV in range, or with ``cfg.partners = k`` those
    it polls (its k nearest in range) and those that poll it."""
    ids = sorted(positions)
    p = np.array([positions[j] for j in ids], dtype=float)
    me = ids.index(uav)
    if cfg.partners == 0:
        d = np.linalg.norm(p - p[me], axis=1)
        return {ids[k] for k in np.flatnonzero(d <= cfg.range_m) if k != me}
    return {ids[b] for b in _partner_table(cfg.partners, float(cfg.range_m), p.tobytes(), len(ids))[me]}


def ranges_of(cfg: UwbConfig, seed: int, period: int, uav: int, positions: dict[int, np.ndarray]) -> list[Range]:
    """Every range UAV ``uav`` measures."""
    out = []
    for j in sorted(ranging_pairs(cfg, uav, positions)):
        r = measure_range(cfg, seed, period, uav, j, float(np.linalg.norm(positions[uav] - positions[j])))
        if r is not None:
            out.append(r)
    return out
