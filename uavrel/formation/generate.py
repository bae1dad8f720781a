"""Random topologies and motions for the 2018 paper's benchmarks (section VII).

Every generator is keyed by numpy SeedSequence entropy (seed, crc32(purpose), *ids), so a
(seed, setting, run index) reproduces every position and every range, independent of the
order in which runs are computed or resumed.

Static (VII-B): n nodes uniform in a 300 x 100 x 100 m box. Tracking (VII-C): the paper
drives 30 UAVs in Unity3D. Two stand-ins, each a file in scenarios/formation/:
:class:`ExpandingConfig` (``expanding``, the paper's regime, below the fast one) and
:class:`MotionConfig` (``fast``). The fast regime starts them uniformly in a small cube at the
centre of a 100 m cube, each with a random heading and a speed in [0, 20] m/s, and lets
the velocity random-walk (white acceleration, sigma_a per axis) with the speed clipped to
[0, 20] m/s. The UAVs are kept inside the cube by a soft wall: within ``wall_margin_m`` of
a face an inward acceleration grows linearly up to ``wall_accel_mps2`` (a hard reflection
remains only as a last resort), and pairs closer than ``min_sep_m`` are pushed apart, so the
network spreads out and becomes sparser over the first slots, as in the paper's Fig. 9.

Defaults (sigma_a = 1 m/s^2, walls 8 m/s^2 over the last 25 m) follow Definition 1: constant
velocity plus acceleration noise. The earlier defaults (3 m/s^2, 12 m/s^2 over 20 m) made
the motion erratic: per-axis RMS acceleration 5.6 m/s^2 and a constant-velocity
prediction from the true past positions off by 7.8 m per slot (5 runs). With these
defaults: 3.75 m/s^2 RMS (mostly the wall turns a 20 m/s UAV needs in a 100 m cube) and
4.5 m, at a mean speed of 12.4 m/s (was 15.4).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np


def rng_for(seed: int, purpose: str, *ids: int) -> np.random.Generator:
    """A generator determined only by (seed, purpose, ids)."""
    entropy = [int(seed), zlib.crc32(purpose.encode()), *[int(i) for i in ids]]
    return np.random.default_rng(np.random.SeedSequence(entropy))


def static_topology(n: int, box_m: tuple[float, float, float], rng: np.random.Generator) -> np.ndarray:
    """(n, 3) uniform positions in [0, box] (metres)."""
    return rng.uniform(0.0, 1.0, size=(n, 3)) * np.asarray(box_m, dtype=float)


@dataclass(frozen=True)
class MotionConfig:
    n: int = 30
    cube_m: float = 100.0
    start_cube_m: float = 30.0     # "deployed randomly in a small space"
    slots: int = 100
    dt_s: float = 1.0
    max_speed_mps: float = 20.0
    sigma_a_mps2: float = 1.0      # white acceleration per axis (Definition 1's motion noise)
    min_sep_m: float = 2.0
    wall_margin_m: float = 25.0
    wall_accel_mps2: float = 8.0


def random_motion(cfg: MotionConfig, rng: np.random.Generator) -> np.ndarray:
    """Ground-truth positions (slots, n, 3) in metres."""
    return random_motion_controls(cfg, rng)[0]


def random_motion_controls(cfg: MotionConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth positions (slots, n, 3), metres, and the commanded accelerations
    (slots, n, 3), m/s^2, world frame: ``acc[t]`` is the acceleration each UAV's autopilot
    delivers between slots t and t + 1 (its random manoeuvre plus its wall steering, within
    its speed limit), i.e. the control u of Definition 1 that eq. 12 applies. What it does
    not command (the reflection of last resort, collision pushes) is process noise."""
    lo = (cfg.cube_m - cfg.start_cube_m) / 2
    p = lo + rng.uniform(0, cfg.start_cube_m, size=(cfg.n, 3))
    heading = rng.normal(size=(cfg.n, 3))
    heading /= np.linalg.norm(heading, axis=1, keepdims=True)
    v = heading * rng.uniform(0, cfg.max_speed_mps, size=(cfg.n, 1))
    out = np.zeros((cfg.slots, cfg.n, 3))
    controls = np.zeros((cfg.slots, cfg.n, 3))
    for t in range(cfg.slots):
        out[t] = p
        acc = rng.normal(0.0, cfg.sigma_a_mps2, size=v.shape)
        near_lo = np.clip(1.0 - p / cfg.wall_margin_m, 0.0, 1.0)
        near_hi = np.clip(1.0 - (cfg.cube_m - p) / cfg.wall_margin_m, 0.0, 1.0)
        acc += cfg.wall_accel_mps2 * (near_lo - near_hi)
        v_old = v
        v = v + acc * cfg.dt_s
        speed = np.linalg.norm(v, axis=1, keepdims=True)
        v = np.where(speed > cfg.max_speed_mps, v * cfg.max_speed_mps / np.maximum(speed, 1e-12), v)
        controls[t] = (v - v_old) / cfg.dt_s
        p = p + v * cfg.dt_s
        low, high = p < 0, p > cfg.cube_m                   # specular reflection at the walls
        p = np.where(low, -p, np.where(high, 2 * cfg.cube_m - p, p))
        v = np.where(low | high, -v, v)
        p = _separate(p, cfg.min_sep_m)
    return out, controls


def _separate(p: np.ndarray, min_sep: float, rounds: int = 3) -> np.ndarray:
    """Collision avoidance: push pairs closer than ``min_sep`` apart along their line."""
    for _ in range(rounds):
        diff = p[:, None, :] - p[None, :, :]
        dist = np.linalg.norm(diff, axis=2)
        np.fill_diagonal(dist, np.inf)
        close = dist < min_sep
        if not close.any():
            break
        push = np.where(close, (min_sep - np.where(close, dist, 0.0)) / 2 / np.maximum(np.where(close, dist, 1.0), 1e-9), 0.0)
        p = p + np.sum(push[:, :, None] * diff, axis=1)
    return p


@dataclass(frozen=True)
class ExpandingConfig:
    """The paper's tracking regime (VII-C, Fig. 9): a swarm that starts in a small space and
    spreads out over the slots. Each slot every UAV takes a new random velocity (heading uniform
    on the sphere, speed uniform in [0, max_speed]), reached by a constant acceleration over the
    slot (Definition 1's B: p += v dt + a dt^2/2), so the motion is a random walk whose steps
    shrink with ``dt_s``: the swarm expands diffusively, not ballistically. The walls are
    commanded (a UAV whose next position would leave the cube takes the mirrored velocity
    component instead, inside its control); only the collision pushes are uncommanded.
    The parameters and the reason for each are in ``scenarios/formation/jsac18-expanding.yaml``.

    Known departure: the commanded wall turn sets the outward component of the new velocity to
    point back in far enough that the slot's mean velocity does, which can exceed 20 m/s for that
    slot; over 30 runs of 100 slots, 59 of 89,100 UAV-slots had a mean speed above 20 m/s
    (at most 30 m/s)."""
    n: int = 30
    cube_m: float = 100.0
    start_cube_m: float = 20.0
    slots: int = 100
    dt_s: float = 0.25
    max_speed_mps: float = 20.0
    min_speed_mps: float = 0.0
    min_sep_m: float = 2.0


def expanding_motion_controls(cfg: ExpandingConfig,
                              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Ground truth (slots, n, 3), metres, and the commanded accelerations (slots, n, 3), m/s^2:
    ``acc[t]`` takes each UAV from its velocity at slot t to the one it drew for slot t + 1."""
    lo = (cfg.cube_m - cfg.start_cube_m) / 2
    p = lo + rng.uniform(0, cfg.start_cube_m, size=(cfg.n, 3))
    v = _random_velocities(cfg, rng)
    out = np.zeros((cfg.slots, cfg.n, 3))
    controls = np.zeros((cfg.slots, cfg.n, 3))
    dt = cfg.dt_s
    for t in range(cfg.slots):
        out[t] = p
        v_new = _random_velocities(cfg, rng)
        a = (v_new - v) / dt
        p_next = p + v * dt + a * dt * dt / 2
        # commanded walls: mirror the component that would leave the cube (the slot's mean
        # velocity (v + v_new) / 2 is what moves the UAV, so flip v_new's component to send it back)
        out_lo, out_hi = p_next < 0, p_next > cfg.cube_m
        flip = out_lo | out_hi
        v_new = np.where(out_lo, np.abs(v_new) + 2 * np.maximum(-v, 0.0),
                         np.where(out_hi, -np.abs(v_new) - 2 * np.maximum(v, 0.0), v_new))
        a = np.where(flip, (v_new - v) / dt, a)
        p_next = p + v * dt + a * dt * dt / 2
        p_next = np.clip(p_next, 0.0, cfg.cube_m)            # last resort (uncommanded)
        controls[t] = a
        v = v_new
        p = _separate(p_next, cfg.min_sep_m)
    return out, controls


def _random_velocities(cfg: ExpandingConfig, rng: np.random.Generator) -> np.ndarray:
    heading = rng.normal(size=(cfg.n, 3))
    heading /= np.linalg.norm(heading, axis=1, keepdims=True)
    return heading * rng.uniform(cfg.min_speed_mps, cfg.max_speed_mps, size=(cfg.n, 1))


def motion_controls(cfg, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Positions and commanded accelerations of either regime (``MotionConfig``: the fast,
    wall-bounded regime; ``ExpandingConfig``: the paper's expanding swarm)."""
    if isinstance(cfg, ExpandingConfig):
        return expanding_motion_controls(cfg, rng)
    return random_motion_controls(cfg, rng)
