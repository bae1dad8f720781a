"""Seeded random generators keyed by purpose and ids.

Every random draw in uavrel comes from ``rng_for(seed, purpose, *ids)`` so that a
measurement depends only on what it is (seed, period, sensor, pair), never on the
order in which a process happens to compute it: a symmetric UWB range has the same
noise at both ends, and a rerun reproduces every measurement.
"""

from __future__ import annotations

import zlib

import numpy as np


def _purpose_key(purpose: str) -> int:
    return zlib.crc32(purpose.encode())


def rng_for(seed: int, purpose: str, *ids: int) -> np.random.Generator:
    """A generator determined only by (seed, purpose, ids)."""
    entropy = [int(seed), _purpose_key(purpose), *[int(i) for i in ids]]
    return np.random.default_rng(np.random.SeedSequence(entropy))


def uniform_for(seed: int, purpose: str, *ids: int) -> float:
    """One U(0,1) draw keyed like :func:`rng_for` (e.g. a loss decision per packet and receiver)."""
    return float(rng_for(seed, purpose, *ids).random())
