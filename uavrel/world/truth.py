"""Ground truth as a pure function of (scenario, seed, period).

Every process can recompute every UAV's true pose, so no ground truth travels on the
radio plane. Poses here are in the *world* frame (x east, y north, z up); estimates and
metrics use UAV 1's body frame of the period (:meth:`World.poses_uav1`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.spatial.distance import pdist, squareform
from scipy.sparse.csgraph import connected_components

from uavrel.lie import Pose, R_from_ypr
from uavrel.rng import rng_for
from uavrel.scenario import FormationConfig, Scenario, ScenarioError


def _random_box(cfg: FormationConfig, n: int, rng: np.random.Generator) -> np.ndarray:
    lo = np.array([-cfg.box_m[0] / 2, -cfg.box_m[1] / 2, cfg.altitude_m[0]])
    hi = np.array([cfg.box_m[0] / 2, cfg.box_m[1] / 2, cfg.altitude_m[1]])
    pts: list[np.ndarray] = []
    for _ in range(200 * n):
        p = rng.uniform(lo, hi)
        if all(np.linalg.norm(p - q) >= cfg.min_separation_m for q in pts):
            pts.append(p)
            if len(pts) == n:
                return np.array(pts)
    raise ScenarioError(
        f"formation: cannot place {n} UAVs {cfg.min_separation_m} m apart in the box; enlarge formation.box_m"
    )


def _grid(cfg: FormationConfig, n: int, rng: np.random.Generator) -> np.ndarray:
    cols = int(np.ceil(np.sqrt(n)))
    idx = np.arange(n)
    xy = np.stack([idx % cols, idx // cols], axis=1) * cfg.spacing_m
    xy = xy - xy.mean(axis=0)
    z = rng.uniform(*cfg.altitude_m, size=n)
    p = np.column_stack([xy, z])
    return p + rng.normal(0.0, cfg.jitter_m, size=p.shape) * np.array([1.0, 1.0, 0.0])


def _staggered(cfg: FormationConfig, n: int, rng: np.random.Generator) -> np.ndarray:
    """Rows offset by half a spacing, sqrt(3)/2 spacing apart: a triangular lattice, every UAV
    ``spacing_m`` from six neighbours. Unlike the square grid, whose squares shear freely when
    only neighbours along rows and columns range, its triangles are rigid."""
    cols = int(np.ceil(np.sqrt(n)))
    idx = np.arange(n)
    row, col = idx // cols, idx % cols
    xy = np.stack([col + 0.5 * (row % 2), row * np.sqrt(3.0) / 2.0], axis=1) * cfg.spacing_m
    xy = xy - xy.mean(axis=0)
    z = rng.uniform(*cfg.altitude_m, size=n)
    p = np.column_stack([xy, z])
    return p + rng.normal(0.0, cfg.jitter_m, size=p.shape) * np.array([1.0, 1.0, 0.0])


def _line(cfg: FormationConfig, n: int, rng: np.random.Generator) -> np.ndarray:
    x = (np.arange(n) - (n - 1) / 2) * cfg.spacing_m
    y = rng.normal(0.0, cfg.jitter_m, size=n)
    z = rng.uniform(*cfg.altitude_m, size=n)
    return np.column_stack([x, y, z])


_GENERATORS = {"random_box": _random_box, "grid": _grid, "staggered": _staggered, "line": _line}


def _connected(p: np.ndarray, radius_m: float) -> bool:
    adj = squareform(pdist(p)) <= radius_m
    n_comp, _ = connected_components(adj, directed=False)
    return n_comp == 1


class World:
    """The true state of the swarm at any period, derived only from the scenario."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.n = scenario.n_uavs
        self.ids = list(range(1, self.n + 1))
        self._p0, self._ypr0 = self._initial()

    def _initial(self) -> tuple[np.ndarray, np.ndarray]:
        s, cfg = self.scenario, self.scenario.formation
        for attempt in range(cfg.max_attempts):
            rng = rng_for(s.seed, "formation", attempt)
            p = _GENERATORS[cfg.kind](cfg, self.n, rng)
            if not cfg.require_connected or _connected(p, s.network.comm_range_m):
                yaw = np.radians(cfg.heading_deg + rng.uniform(-cfg.heading_spread_deg, cfg.heading_spread_deg, self.n))
                tilt = np.radians(rng.uniform(-cfg.tilt_spread_deg, cfg.tilt_spread_deg, (self.n, 2)))
                return p, np.column_stack([yaw, tilt])
        raise ScenarioError(
            f"formation: no connected radio graph in {cfg.max_attempts} attempts; "
            "shrink formation.box_m or raise network.comm_range_m"
        )

    def positions(self, period: int = 0) -> np.ndarray:
        """(n, 3) world positions in ``period`` (scenario ``motion``: static, Brownian steps, or a
        formation flight with per-UAV offsets from its slots)."""
        m = self.scenario.motion
        if m.model == "static" or period == 0:
            return self._p0.copy()
        if m.model == "brownian":
            return self._p0 + _brownian_offsets(self.scenario.seed, self.n, period, m.sigma_m)
        c0 = self._p0.mean(axis=0)
        yaw = self._flight_yaw(period)
        Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        slots = c0 + self._flight_path(period) + (self._p0 - c0) @ Rz.T
        return slots + m.sigma_m * self._wander(period, 3)

    def _flight_yaw(self, period: int) -> float:
        m = self.scenario.motion
        return float(np.radians(m.turn_rate_deg_s) * period * m.period_s)

    def _wander(self, period: int, dims: int) -> np.ndarray:
        """(n, dims) offsets of the UAVs from their slots in a flight, in units of the amplitude:
        per UAV and axis a sine of its own period (20-50 s) and phase, zero at period 0. A UAV's
        offset from its slot is continuous in time (it has a bounded speed), so it is a smooth
        function of time rather than a fresh draw each period."""
        t = period * self.scenario.motion.period_s
        rng = rng_for(self.scenario.seed, "flight-wander", dims)
        f = 1.0 / rng.uniform(20.0, 50.0, size=(self.n, dims))
        ph = rng.uniform(0.0, 2.0 * np.pi, size=(self.n, dims))
        return np.sin(2.0 * np.pi * f * t + ph) - np.sin(ph)

    def _flight_path(self, period: int) -> np.ndarray:
        """Displacement of the formation centre after ``period`` periods: its velocity turning at the
        turn rate (an arc; a straight line at rate 0)."""
        m = self.scenario.motion
        v = np.asarray(m.velocity_mps, dtype=float)
        t = period * m.period_s
        w = np.radians(m.turn_rate_deg_s)
        if abs(w) < 1e-12:
            return v * t
        s, c = np.sin(w * t), np.cos(w * t)
        vx, vy = v[0], v[1]
        return np.array([(s * vx + (c - 1.0) * vy) / w, ((1.0 - c) * vx + s * vy) / w, v[2] * t])

    def poses(self, period: int = 0) -> dict[int, Pose]:
        """True body-to-world poses by UAV id."""
        p = self.positions(period)
        ypr = self._ypr0.copy()
        m = self.scenario.motion
        if m.model == "brownian" and period > 0 and m.yaw_sigma_deg > 0:
            ypr[:, 0] += np.radians(_brownian_offsets(self.scenario.seed + 7919, self.n, period, m.yaw_sigma_deg)[:, 0])
        if m.model == "flight" and period > 0:
            ypr[:, 0] += self._flight_yaw(period)
            if m.yaw_sigma_deg > 0:
                ypr[:, 0] += np.radians(m.yaw_sigma_deg) * self._wander(period, 1)[:, 0]
        return {i + 1: Pose(R_from_ypr(*ypr[i]), p[i]) for i in range(self.n)}

    def poses_uav1(self, period: int = 0) -> dict[int, Pose]:
        """True poses in UAV 1's body frame of the period (the estimation's global frame)."""
        poses = self.poses(period)
        inv1 = poses[1].inverse()
        return {i: inv1.compose(T) for i, T in poses.items()}

    def distance_matrix(self, period: int = 0) -> np.ndarray:
        return squareform(pdist(self.positions(period)))

    def comm_neighbours(self, period: int = 0) -> dict[int, set[int]]:
        """Unit-disk radio graph on ground truth."""
        d = self.distance_matrix(period)
        r = self.scenario.network.comm_range_m
        return {i + 1: {j + 1 for j in range(self.n) if j != i and d[i, j] <= r} for i in range(self.n)}


@lru_cache(maxsize=64)
def _brownian_cached(seed: int, n: int, period: int, sigma: float) -> np.ndarray:
    steps = [rng_for(seed, "motion", k).normal(0.0, sigma, size=(n, 3)) for k in range(1, period + 1)]
    return np.sum(steps, axis=0)


def _brownian_offsets(seed: int, n: int, period: int, sigma: float) -> np.ndarray:
    return _brownian_cached(seed, n, period, float(sigma)).copy()
