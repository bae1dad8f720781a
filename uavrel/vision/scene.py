"""A deterministic procedural 3-D scene for the rendered front end.

The scene is a square tile of side ``scene_size_m`` centred on the world origin and
repeated periodically (so any formation position has ground under it): a textured
ground (field patchwork, roads, trees, multi-scale noise) on a gentle terrain height
field, plus box buildings in clusters and scattered. Everything is drawn from RNGs
keyed by ``(seed, "scene-...")`` so every agent process builds the identical scene
locally; nothing about it travels on the radio plane.

World frame: x east, y north, z up, ground near z = 0 (metres). Texture texel (i, j)
of level L covers world x in [-S/2 + j·τ_L, -S/2 + (j+1)·τ_L) (and likewise y with i),
τ_L = texel_m · 2^L, so texture coordinates are ``(x + S/2)/τ_L - 0.5``.

Memory: the base texture is (S/τ)² bytes (16.8 MB at the defaults) plus a third for its
pyramid; the detail layer is (P/τ_d)² bytes (9.4 MB). Build time about 1–2 s.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from uavrel.rng import rng_for
from uavrel.vision.config import RenderedConfig

log = logging.getLogger(__name__)

#: Angle of the detail layer's axes relative to the world axes (rad); breaks alignment
#: between the base and detail periods so their sum never visibly repeats.
DETAIL_ANGLE_RAD = 0.5235987755982988 * 0.7  # 21 degrees


@dataclass(frozen=True)
class Boxes:
    """Box buildings as arrays: centre (n,2), half sizes (n,2), yaw (n,), base z and top z (n,), shade ids."""

    centre_xy: np.ndarray
    half_xy: np.ndarray
    yaw: np.ndarray
    z_base: np.ndarray
    z_top: np.ndarray
    tex_origin_px: np.ndarray  # (n, 5, 2): per face (roof, 4 walls) origin in base-texture pixels

    def __len__(self) -> int:
        return int(self.centre_xy.shape[0])


@dataclass(frozen=True)
class Scene:
    """Ground texture pyramid, detail pyramid, terrain height map and buildings."""

    size_m: float
    texel_m: float
    texture: tuple[np.ndarray, ...]  # base pyramid, uint8, level 0 first
    detail_texel_m: float
    detail_period_m: float
    detail: tuple[np.ndarray, ...]  # detail pyramid, uint8, 128 = no change
    height_step_m: float
    height: np.ndarray  # float32 (n, n) periodic terrain height (m)
    boxes: Boxes

    def terrain_height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Terrain height (m) at world points (bilinear, periodic)."""
        x = np.asarray(x, dtype=np.float32)
        y = np.asarray(y, dtype=np.float32)
        mx, my = self.height_coords(x, y)
        out = cv2.remap(self.height, mx.reshape(-1, 1), my.reshape(-1, 1), cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        return out.reshape(x.shape)

    def height_coords(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height-map pixel coordinates of world points (float32)."""
        h = np.float32(self.size_m / 2.0)
        inv = np.float32(1.0 / self.height_step_m)
        return (x + h) * inv - np.float32(0.5), (y + h) * inv - np.float32(0.5)


# ----------------------------------------------------------------------------- helpers


def _periodic_noise(rng: np.random.Generator, n_px: int, cell_px: int) -> np.ndarray:
    """Smooth periodic value noise in [-1, 1] on an (n_px, n_px) grid with lattice step ``cell_px``."""
    n_cells = max(1, n_px // cell_px)
    lat = rng.uniform(-1.0, 1.0, (n_cells, n_cells)).astype(np.float32)
    pad = 2
    lat = np.pad(lat, pad, mode="wrap")
    size = (n_cells + 2 * pad) * cell_px
    up = cv2.resize(lat, (size, size), interpolation=cv2.INTER_CUBIC)
    o = pad * cell_px
    out = up[o : o + n_cells * cell_px, o : o + n_cells * cell_px]
    if out.shape[0] != n_px:
        out = cv2.resize(out, (n_px, n_px), interpolation=cv2.INTER_LINEAR)
    return out


def _shifts(pts: np.ndarray, n_px: int, reach: float) -> list[np.ndarray]:
    """Copies of ``pts`` shifted by ±n_px so a primitive crossing the tile border wraps."""
    out = [pts]
    lo, hi = pts.min(axis=0) - reach, pts.max(axis=0) + reach
    sx = [0] + ([n_px] if lo[0] < 0 else []) + ([-n_px] if hi[0] >= n_px else [])
    sy = [0] + ([n_px] if lo[1] < 0 else []) + ([-n_px] if hi[1] >= n_px else [])
    for dx in sx:
        for dy in sy:
            if dx or dy:
                out.append(pts + np.array([dx, dy], dtype=pts.dtype))
    return out


def _poly(img: np.ndarray, pts: np.ndarray, value: int) -> None:
    n_px = img.shape[0]
    for p in _shifts(pts, n_px, 0.0):
        cv2.fillConvexPoly(img, np.round(p * 16).astype(np.int32), int(value), cv2.LINE_AA, 4)


def _circles(img: np.ndarray, centres: np.ndarray, radii: np.ndarray, values: np.ndarray) -> None:
    n_px = img.shape[0]
    c16 = np.round(centres * 16).astype(np.int64)
    r16 = np.maximum(np.round(radii * 16), 8).astype(np.int64)
    for (x, y), r, v in zip(c16.tolist(), r16.tolist(), values.tolist()):
        cv2.circle(img, (x, y), r, int(v), -1, cv2.LINE_AA, 4)
        if x < r or y < r or x >= n_px * 16 - r or y >= n_px * 16 - r:
            for p in _shifts(np.array([[x, y]]) / 16.0, n_px, r / 16.0)[1:]:
                cv2.circle(img, (int(p[0, 0] * 16), int(p[0, 1] * 16)), r, int(v), -1, cv2.LINE_AA, 4)


def _wrap_filter(fn: "callable", a: np.ndarray, pad: int) -> np.ndarray:
    """Apply an image filter as if ``a`` were periodic (OpenCV filters have no wrap border)."""
    p = np.pad(a, pad, mode="wrap")
    return fn(p)[pad:-pad, pad:-pad]


def pyr_down_wrap(a: np.ndarray) -> np.ndarray:
    """cv2.pyrDown of a periodic image (side even)."""
    p = np.pad(a, 4, mode="wrap")
    return cv2.pyrDown(p)[2:-2, 2:-2]


# ----------------------------------------------------------------------------- ground


def _ground_texture(cfg: RenderedConfig, seed: int) -> np.ndarray:
    """Base ground texture (uint8, periodic) at ``texel_m``."""
    n = int(round(cfg.scene_size_m / cfg.texel_m))
    px_per_m = 1.0 / cfg.texel_m
    area_km2 = (cfg.scene_size_m / 1000.0) ** 2
    rng = rng_for(seed, "scene-ground")
    img = np.full((n, n), 110, np.uint8)
    # Patchwork of convex polygons (fields, lots, clearings): later ones overlap earlier ones.
    n_fields = int(cfg.fields_per_km2 * area_km2)
    for _ in range(n_fields):
        c = rng.uniform(0, n, 2)
        k = int(rng.integers(3, 7))
        size = rng.uniform(15.0, 160.0) * px_per_m
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = size * rng.uniform(0.5, 1.0, k)
        pts = c + np.stack([np.cos(ang) * rad, np.sin(ang) * rad * rng.uniform(0.4, 1.0)], axis=1)
        _poly(img, pts, int(rng.integers(45, 205)))
    # Multi-scale intensity variation inside the fields.
    acc = img.astype(np.float32)
    for cell_m, amp in ((180.0, 22.0), (45.0, 14.0), (10.0, 9.0), (3.0, 7.0)):
        acc += amp * _periodic_noise(rng, n, max(2, int(cell_m * px_per_m)))
    img = np.clip(acc, 0, 255).astype(np.uint8)
    del acc
    # Roads: wandering polylines, dark asphalt or light gravel.
    n_roads = int(cfg.roads_per_km2 * area_km2)
    for _ in range(n_roads):
        p = rng.uniform(0, n, 2)
        heading = rng.uniform(0, 2 * np.pi)
        pts = [p.copy()]
        for _ in range(int(rng.integers(4, 14))):
            heading += rng.normal(0.0, 0.35)
            p = p + rng.uniform(30.0, 120.0) * px_per_m * np.array([np.cos(heading), np.sin(heading)])
            pts.append(p.copy())
        pts_a = np.array(pts)
        width = max(1, int(rng.uniform(3.0, 8.0) * px_per_m))
        val = int(rng.choice([rng.integers(50, 80), rng.integers(175, 215)]))
        for q in _shifts(pts_a, n, width):
            cv2.polylines(img, [np.round(q * 16).astype(np.int32)], False, val, width, cv2.LINE_AA, 4)
    # Trees and bushes: clustered dark discs with a lighter crown spot.
    n_trees = int(cfg.trees_per_km2 * area_km2)
    n_clusters = max(1, n_trees // 150)
    centres = rng.uniform(0, n, (n_clusters, 2))
    spread = rng.uniform(10.0, 60.0, n_clusters) * px_per_m
    which = rng.integers(0, n_clusters, n_trees)
    pos = (centres[which] + rng.normal(0.0, 1.0, (n_trees, 2)) * spread[which, None]) % n
    radii = rng.uniform(0.8, 4.0, n_trees) * px_per_m
    _circles(img, pos, radii, rng.integers(15, 75, n_trees))
    light = rng.random(n_trees) < 0.5
    _circles(img, pos[light] - radii[light, None] * 0.3, radii[light] * 0.45, rng.integers(60, 120, int(light.sum())))
    # Small bright objects (rocks, vehicles, sheds).
    n_small = n_trees // 4
    pos = rng.uniform(0, n, (n_small, 2))
    _circles(img, pos, rng.uniform(0.4, 1.5, n_small) * px_per_m, rng.integers(170, 250, n_small))
    # Per-texel grain.
    grain = rng.normal(0.0, 5.0, (n, n)).astype(np.float32)
    return np.clip(img.astype(np.float32) + grain, 0, 255).astype(np.uint8)


def _detail_texture(cfg: RenderedConfig, seed: int) -> np.ndarray:
    """Zero-mean high-frequency detail (uint8 offset by 128, periodic) at ``detail_texel_m``: grass, pebbles."""
    n = int(round(cfg.detail_period_m / cfg.detail_texel_m))
    px_per_m = 1.0 / cfg.detail_texel_m
    rng = rng_for(seed, "scene-detail")
    img = np.full((n, n), 128, np.uint8)
    n_blobs = int(0.6 * cfg.detail_period_m**2)
    pos = rng.uniform(0, n, (n_blobs, 2))
    _circles(img, pos, rng.uniform(0.06, 0.35, n_blobs) * px_per_m, rng.integers(78, 178, n_blobs))
    acc = img.astype(np.float32) - 128.0
    acc += 10.0 * _periodic_noise(rng, n, max(2, int(0.8 * px_per_m)))
    acc += rng.normal(0.0, 6.0, (n, n)).astype(np.float32)
    # Remove what the base texture already holds (wavelengths above ~2 base texels).
    k = int(2 * cfg.texel_m * px_per_m) | 1
    acc -= _wrap_filter(lambda a: cv2.GaussianBlur(a, (0, 0), k / 2.0), acc, 4 * k)
    return (np.clip(acc, -120, 120) + 128.0).astype(np.uint8)


def _terrain(cfg: RenderedConfig, seed: int) -> tuple[float, np.ndarray]:
    """Periodic terrain height map (float32 m) with step about wavelength/32."""
    step = max(2.0, cfg.terrain_wavelength_m / 32.0)
    n = max(8, int(round(cfg.scene_size_m / step)))
    step = cfg.scene_size_m / n
    rng = rng_for(seed, "scene-terrain")
    h = np.zeros((n, n), np.float32)
    wl, amp = cfg.terrain_wavelength_m, 1.0
    while wl >= 4 * step:
        h += amp * _periodic_noise(rng, n, max(1, int(round(wl / step))))
        wl, amp = wl / 2.0, amp * 0.45
    if cfg.terrain_amplitude_m > 0:
        h = (h - h.min()) / max(float(h.max() - h.min()), 1e-6) * cfg.terrain_amplitude_m
    else:
        h[:] = 0.0
    return step, h.astype(np.float32)


def _boxes(cfg: RenderedConfig, seed: int, height_of: "callable", tex_px: int) -> Boxes:
    rng = rng_for(seed, "scene-buildings")
    S = cfg.scene_size_m
    area_km2 = (S / 1000.0) ** 2
    cxy, half, yaw = [], [], []
    for _ in range(int(cfg.towns_per_km2 * area_km2)):
        c = rng.uniform(-S / 2, S / 2, 2)
        a = rng.uniform(0, np.pi / 2)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        block = rng.uniform(25.0, 45.0)
        for _ in range(int(rng.integers(cfg.buildings_per_town[0], cfg.buildings_per_town[1] + 1))):
            g = rng.integers(-4, 5, 2) * block
            cxy.append(c + R @ (g + rng.uniform(-3, 3, 2)))
            half.append(rng.uniform(*cfg.building_size_m, 2) / 2 * min(1.0, block / 36.0))
            yaw.append(a)
    n_sc = int(cfg.scattered_buildings_per_km2 * area_km2)
    cxy.extend(rng.uniform(-S / 2, S / 2, (n_sc, 2)))
    half.extend(rng.uniform(*cfg.building_size_m, (n_sc, 2)) / 2)
    yaw.extend(rng.uniform(0, np.pi, n_sc))
    if not cxy:
        z = np.zeros((0,))
        return Boxes(np.zeros((0, 2)), np.zeros((0, 2)), z, z, z, np.zeros((0, 5, 2)))
    cxy_a = (np.array(cxy) + S / 2) % S - S / 2
    half_a, yaw_a = np.array(half), np.array(yaw)
    # Base below the lowest terrain point of the footprint so no box floats on a slope.
    corners = []
    for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        dx, dy = sx * half_a[:, 0], sy * half_a[:, 1]
        corners.append(height_of(cxy_a[:, 0] + np.cos(yaw_a) * dx - np.sin(yaw_a) * dy,
                                 cxy_a[:, 1] + np.sin(yaw_a) * dx + np.cos(yaw_a) * dy))
    ground = np.min(np.stack(corners + [height_of(cxy_a[:, 0], cxy_a[:, 1])]), axis=0)
    z_base = ground - 1.0
    z_top = ground + rng.uniform(*cfg.building_height_m, len(cxy_a))
    # Each face borrows a unique region of the ground texture (no repeated facades).
    tex = rng.uniform(200, tex_px - 200 - 2 * 60 / cfg.texel_m, (len(cxy_a), 5, 2))
    return Boxes(cxy_a, half_a, yaw_a, z_base, z_top, tex)


def build_scene(config: RenderedConfig, seed: int) -> Scene:
    """The scene of a scenario seed (deterministic; about 1–2 s at the defaults)."""
    base = _ground_texture(config, seed)
    levels = [base]
    while min(levels[-1].shape) > 64:
        levels.append(pyr_down_wrap(levels[-1]))
    detail = _detail_texture(config, seed)
    detail_levels = [detail, pyr_down_wrap(detail)]
    step, height = _terrain(config, seed)
    scene = Scene(
        size_m=config.scene_size_m,
        texel_m=config.texel_m,
        texture=tuple(levels),
        detail_texel_m=config.detail_texel_m,
        detail_period_m=config.detail_period_m,
        detail=tuple(detail_levels),
        height_step_m=step,
        height=height,
        boxes=Boxes(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 5, 2))),
    )
    boxes = _boxes(config, seed, scene.terrain_height, base.shape[0])
    log.debug("scene seed=%d: %d px texture, %d buildings", seed, base.shape[0], len(boxes))
    return Scene(**{**scene.__dict__, "boxes": boxes})
