"""A deterministic procedural 3-D scene for the rendered front end, built tile by tile.

The scene is a square of side ``scene_size_m`` centred on the world origin and
repeated periodically (so any formation position has ground under it): a textured
ground (field patchwork, roads, trees, multi-scale noise) on a gentle terrain height
field, plus box buildings in clusters and scattered. Everything is drawn from RNGs
keyed by ``(seed, "scene-...")`` so every agent process builds the identical scene
locally; nothing about it travels on the radio plane.

Cheap per agent: :func:`build_scene` makes only the *vector* description — field
polygons, road segments, tree discs, buildings, noise lattices, the terrain height map
(a few MB, well under a second) — and the ground texture is rasterised lazily, one
tile of one mip level at a time, when a camera first samples it (:class:`TileSet`).
A tile of level L is a pure function of (seed, L, tile index): it is drawn directly
at that level's resolution from the primitives that touch it (anti-aliased polygons
and discs; discs smaller than a texel and a half are splatted as area-weighted
coverage so the level's mean matches the finer ones), never derived from a
neighbouring tile or a finer level. So an image does not depend on which other
tiles a process happens to hold: a swarm agent that builds only its own view's tiles
renders bit-identically to the simulator that holds everyone's.

World frame: x east, y north, z up, ground near z = 0 (metres). Texel (i, j) of level
L covers world x in [-S/2 + j·τ_L, -S/2 + (j+1)·τ_L) (and likewise y with i),
τ_L = texel_m · 2^L, so texture coordinates are ``(x + S/2)/τ_L - 0.5``. Every level
has tiles of TILE_PX² texels (fewer at the coarsest levels, where one tile is the whole
period), so a tile of level L is TILE_PX·τ_L metres wide and a view needs a few tens of
tiles per level whatever its range.

Memory: a tile is 16 KB; one view paints ~100-300 of them (2-5 MB, ~1 s on first sight of an
area) — only the tiles its pixels reach, not their bounding box; the whole period at every level
would be 22 MB of ground and 1.3 MB of detail (the defaults), bounded however long a run flies.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import cv2
import numpy as np

from uavrel.rng import rng_for
from uavrel.vision.config import RenderedConfig

log = logging.getLogger(__name__)

#: Angle of the detail layer's axes relative to the world axes (rad); breaks alignment
#: between the base and detail periods so their sum never visibly repeats.
DETAIL_ANGLE_RAD = 0.5235987755982988 * 0.7  # 21 degrees
#: Texels per tile side at every level (16 KB per uint8 tile).
TILE_PX = 128
#: Side of the facade atlas (level-0 texels) that building faces take their texture from.
FACADE_PX = 1024
#: Discs with a radius under this many texels are splatted as coverage instead of drawn.
SPLAT_BELOW_TEXELS = 1.5


@dataclass(frozen=True)
class Boxes:
    """Box buildings as arrays: centre (n,2), half sizes (n,2), yaw (n,), base z and top z (n,), facade origins."""

    centre_xy: np.ndarray
    half_xy: np.ndarray
    yaw: np.ndarray
    z_base: np.ndarray
    z_top: np.ndarray
    tex_origin_px: np.ndarray  # (n, 5, 2): per face (roof, 4 walls) origin in facade-atlas level-0 texels

    def __len__(self) -> int:
        return int(self.centre_xy.shape[0])


# ----------------------------------------------------------------------------- primitives


@dataclass(frozen=True)
class Discs:
    """Filled discs (trees, crowns, rocks; detail blobs) in draw order, binned on a square grid for lookup."""

    pos: np.ndarray  # (n, 2) float64 metres in [0, period), from the -S/2 corner
    radius: np.ndarray  # (n,) metres
    value: np.ndarray  # (n,) grey level
    bin_m: float
    n_bins: int
    starts: np.ndarray  # CSR: discs of bin b are order[starts[b]:starts[b+1]]
    order: np.ndarray

    @classmethod
    def binned(cls, pos: np.ndarray, radius: np.ndarray, value: np.ndarray, period: float, n_bins: int) -> "Discs":
        bin_m = period / n_bins
        b = (np.floor(pos[:, 1] / bin_m).astype(np.int64) % n_bins) * n_bins + np.floor(pos[:, 0] / bin_m).astype(np.int64) % n_bins
        order = np.argsort(b, kind="stable")
        starts = np.searchsorted(b[order], np.arange(n_bins * n_bins + 1))
        return cls(pos, radius, value, bin_m, n_bins, starts, order)

    def near(self, x0: float, y0: float, side: float) -> np.ndarray:
        """Indices (draw order) of discs whose bin is within one bin of the square [x0, x0+side)² (metres, periodic);
        a superset of the discs touching it (the caller tests the exact extent)."""
        nb, bm = self.n_bins, self.bin_m
        i0, i1 = int(np.floor(y0 / bm)) - 1, int(np.floor((y0 + side) / bm)) + 1
        j0, j1 = int(np.floor(x0 / bm)) - 1, int(np.floor((x0 + side) / bm)) + 1
        ii = np.unique(np.arange(i0, i1 + 1) % nb)
        jj = np.unique(np.arange(j0, j1 + 1) % nb)
        bins = (ii[:, None] * nb + jj[None, :]).ravel()
        a, b = self.starts[bins], self.starts[bins + 1]
        lens = b - a
        total = int(lens.sum())
        if total == 0:
            return np.zeros(0, np.int64)
        # Concatenated ranges a[i]:b[i] without a Python loop.
        pos = np.arange(total) - np.repeat(np.cumsum(lens) - lens, lens) + np.repeat(a, lens)
        return np.sort(self.order[pos])


@dataclass(frozen=True)
class GroundPrimitives:
    """Vector description of the ground texture (metres from the -S/2 corner, periodic with S)."""

    field_centre: np.ndarray  # (n, 2)
    field_verts: np.ndarray  # (n, 6, 2) relative to the centre (repeated last vertex when fewer)
    field_reach: np.ndarray  # (n,)
    field_value: np.ndarray  # (n,)
    road_a: np.ndarray  # (m, 2) segment start (unwrapped)
    road_b: np.ndarray  # (m, 2) segment end
    road_width: np.ndarray  # (m,) metres
    road_value: np.ndarray  # (m,)
    discs: Discs
    noise: tuple[tuple[float, float, np.ndarray], ...]  # (cell m, amplitude, periodic lattice) per octave


@dataclass(frozen=True)
class DetailPrimitives:
    discs: Discs
    noise: tuple[tuple[float, float, np.ndarray], ...]


# ----------------------------------------------------------------------------- tiles


@dataclass
class TileSet:
    """Lazily rasterised tiles of a periodic mip pyramid: ``tile(level, i, j)`` draws a tile once and keeps it.

    ``mosaic`` assembles the tiles covering a texel rectangle of one level into one array
    (tile-aligned, so its origin depends only on the rectangle)."""

    period_px: int  # level-0 texels per period
    n_levels: int
    painter: object  # callable(level, i, j, n_px) -> uint8 (n_px, n_px)
    tiles: dict = field(default_factory=dict)

    def tile_px(self, level: int) -> int:
        return min(TILE_PX, self.period_px >> level)

    def tiles_per_side(self, level: int) -> int:
        return (self.period_px >> level) // self.tile_px(level)

    def tile(self, level: int, i: int, j: int) -> np.ndarray:
        key = (level, i, j)
        t = self.tiles.get(key)
        if t is None:
            t = self.tiles[key] = self.painter(level, i, j, self.tile_px(level))
        return t

    def mosaic(self, level: int, x0: int, y0: int, x1: int, y1: int,
               need: frozenset | None = None) -> tuple[np.ndarray, int, int]:
        """(array, ox, oy): texels [x0, x1] × [y0, y1] of ``level`` (inclusive, unwrapped) lie at
        array[y - oy, x - ox]; the array is the union of the tiles holding them. With ``need`` (a set
        of unwrapped (i, j) tile indices) only those tiles are drawn in; the others hold a constant
        grey whatever this process has cached, so the result never depends on the cache."""
        n, T = self.tile_px(level), self.tiles_per_side(level)
        tx0, tx1, ty0, ty1 = x0 // n, x1 // n, y0 // n, y1 // n
        out = np.empty(((ty1 - ty0 + 1) * n, (tx1 - tx0 + 1) * n), np.uint8)
        for a, ti in enumerate(range(ty0, ty1 + 1)):
            for b, tj in enumerate(range(tx0, tx1 + 1)):
                dst = out[a * n : (a + 1) * n, b * n : (b + 1) * n]
                if need is None or (ti, tj) in need:
                    dst[:] = self.tile(level, ti % T, tj % T)
                else:
                    dst[:] = 128
        return out, tx0 * n, ty0 * n

    @property
    def nbytes(self) -> int:
        return sum(t.nbytes for t in self.tiles.values())


@dataclass(frozen=True)
class Scene:
    """Lazily tiled ground and detail pyramids, terrain height map, buildings and their facade atlas."""

    size_m: float
    texel_m: float
    ground: TileSet
    detail_texel_m: float
    detail_period_m: float
    detail: TileSet
    height_step_m: float
    height: np.ndarray  # float32 (n, n) periodic terrain height (m)
    boxes: Boxes
    facade: tuple[np.ndarray, ...]  # facade atlas pyramid (uint8), level 0 at texel_m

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

    @property
    def n_levels(self) -> int:
        return self.ground.n_levels

    @property
    def n_detail_levels(self) -> int:
        return self.detail.n_levels


# ----------------------------------------------------------------------------- rasterising helpers


def _lattices(seed: int, purpose: str, period: float, octaves: tuple[tuple[float, float], ...]):
    out = []
    for o, (cell_m, amp) in enumerate(octaves):
        p = max(1, int(round(period / cell_m)))
        out.append((period / p, amp, rng_for(seed, purpose, o).uniform(-1.0, 1.0, (p, p)).astype(np.float32)))
    return tuple(out)


def _noise(octaves, x0: float, y0: float, tau: float, n: int) -> np.ndarray:
    """Sum of periodic value-noise octaves (bicubic in the lattice) at the texel centres of a tile.

    Each octave is one ``cv2.remap`` of the few lattice values around the tile. An octave
    whose cell is under two texels is attenuated by cell / (2 τ), roughly the box filter a
    coarser texel applies to it."""
    out = np.zeros((n, n), np.float32)
    c = (np.arange(n, dtype=np.float64) + 0.5) * tau
    for cell, amp, lat in octaves:
        if cell < 2.0 * tau:
            amp = amp * cell / (2.0 * tau)
        if amp < 0.25:
            continue
        p = lat.shape[0]
        u, v = (x0 + c) / cell, (y0 + c) / cell
        iu, iv = int(np.floor(u[0])) - 2, int(np.floor(v[0])) - 2
        nu, nv = int(np.floor(u[-1])) - iu + 4, int(np.floor(v[-1])) - iv + 4
        block = lat[np.ix_(np.arange(iv, iv + nv) % p, np.arange(iu, iu + nu) % p)]
        mx = np.broadcast_to((u - iu).astype(np.float32)[None, :], (n, n))
        my = np.broadcast_to((v - iv).astype(np.float32)[:, None], (n, n))
        out += np.float32(amp) * cv2.remap(block, np.ascontiguousarray(mx), np.ascontiguousarray(my), cv2.INTER_CUBIC,
                                           borderMode=cv2.BORDER_REPLICATE)
    return out


def _rel(p: np.ndarray, ref: np.ndarray, period: float) -> np.ndarray:
    """Periodic offset of points from ``ref`` in [-period/2, period/2)."""
    return (p - ref + period / 2.0) % period - period / 2.0


def _discs(img: np.ndarray, d: Discs, idx: np.ndarray, x0: float, y0: float, tau: float, period: float,
           offset: float = 0.0) -> None:
    """Draw discs ``idx`` (in order) into a tile whose corner is (x0, y0) m; small ones are splatted."""
    if idx.size == 0:
        return
    n = img.shape[0]
    side = n * tau
    ctr = np.array([x0 + side / 2.0, y0 + side / 2.0])
    rel = _rel(d.pos[idx], ctr, period)
    r = d.radius[idx]
    inside = (np.abs(rel) <= side / 2.0 + r[:, None] + tau).all(axis=1)
    idx, rel, r = idx[inside], rel[inside], r[inside]
    px = (rel + side / 2.0) / tau - 0.5  # pixel coordinates (centre convention)
    rp = r / tau
    v = d.value[idx] + offset
    small = rp < SPLAT_BELOW_TEXELS
    if small.any():
        # Area-weighted coverage, bilinearly splatted: img <- img (1 - A) + V, A = sum of coverages.
        ps, a = px[small], np.minimum(np.pi * rp[small] ** 2, 4.0)
        i0 = np.floor(ps).astype(np.int64)
        f = ps - i0
        # A one-texel border catches the splats that reach just outside, then is cut off.
        m = n + 2
        jx, jy = np.clip(i0[:, 0] + 1, 0, m - 2), np.clip(i0[:, 1] + 1, 0, m - 2)
        base = jy * m + jx
        av = a * v[small]
        A = np.zeros(m * m)
        V = np.zeros(m * m)
        for off, w in ((0, (1 - f[:, 0]) * (1 - f[:, 1])), (1, f[:, 0] * (1 - f[:, 1])),
                       (m, (1 - f[:, 0]) * f[:, 1]), (m + 1, f[:, 0] * f[:, 1])):
            A += np.bincount(base + off, a * w, m * m)
            V += np.bincount(base + off, av * w, m * m)
        A, V = A.reshape(m, m)[1:-1, 1:-1], V.reshape(m, m)[1:-1, 1:-1]
        cov = np.minimum(A, 1.0)
        img[:] = np.clip(img * (1.0 - cov) + V * (cov / np.maximum(A, 1e-12)) + 0.5, 0, 255).astype(np.uint8)
    big = ~small
    for (x, y), rr, vv in zip(np.round(px[big] * 16).astype(np.int64).tolist(),
                              np.round(rp[big] * 16).astype(np.int64).tolist(), v[big].tolist()):
        cv2.circle(img, (x, y), rr, int(vv), -1, cv2.LINE_AA, 4)


# ----------------------------------------------------------------------------- ground


def _ground_primitives(cfg: RenderedConfig, seed: int) -> GroundPrimitives:
    S = cfg.scene_size_m
    area_km2 = (S / 1000.0) ** 2
    rng = rng_for(seed, "scene-fields")
    n_f = int(cfg.fields_per_km2 * area_km2)
    centre = rng.uniform(0, S, (n_f, 2))
    k = rng.integers(3, 7, n_f)
    size = rng.uniform(15.0, 160.0, n_f)
    ang = rng.uniform(0, 2 * np.pi, (n_f, 6))
    ang[np.arange(6)[None, :] >= k[:, None]] = np.inf
    ang = np.sort(ang, axis=1)
    ang = np.where(np.isfinite(ang), ang, ang[np.arange(n_f), k - 1][:, None])
    rad = size[:, None] * rng.uniform(0.5, 1.0, (n_f, 6))
    squash = rng.uniform(0.4, 1.0, (n_f, 1))
    verts = np.stack([np.cos(ang) * rad, np.sin(ang) * rad * squash], axis=2)
    reach = np.abs(verts).max(axis=(1, 2))
    value = rng.integers(45, 205, n_f)
    # Roads: wandering polylines, dark asphalt or light gravel, kept as segments.
    rng = rng_for(seed, "scene-roads")
    ra, rb, rw, rv = [], [], [], []
    for _ in range(int(cfg.roads_per_km2 * area_km2)):
        p = rng.uniform(0, S, 2)
        heading = rng.uniform(0, 2 * np.pi)
        width = rng.uniform(3.0, 8.0)
        val = int(rng.choice([rng.integers(50, 80), rng.integers(175, 215)]))
        for _ in range(int(rng.integers(4, 14))):
            heading += rng.normal(0.0, 0.35)
            q = p + rng.uniform(30.0, 120.0) * np.array([np.cos(heading), np.sin(heading)])
            ra.append(p); rb.append(q); rw.append(width); rv.append(val)
            p = q
    # Trees and bushes: clustered dark discs with a lighter crown spot; small bright objects.
    rng = rng_for(seed, "scene-trees")
    n_t = int(cfg.trees_per_km2 * area_km2)
    n_c = max(1, n_t // 150)
    centres = rng.uniform(0, S, (n_c, 2))
    spread = rng.uniform(10.0, 60.0, n_c)
    which = rng.integers(0, n_c, n_t)
    pos = (centres[which] + rng.normal(0.0, 1.0, (n_t, 2)) * spread[which, None]) % S
    radii = rng.uniform(0.8, 4.0, n_t)
    vals = rng.integers(15, 75, n_t)
    light = rng.random(n_t) < 0.5
    lpos = (pos[light] - radii[light, None] * 0.3) % S
    lrad, lval = radii[light] * 0.45, rng.integers(60, 120, int(light.sum()))
    n_s = n_t // 4
    spos, srad, sval = rng.uniform(0, S, (n_s, 2)), rng.uniform(0.4, 1.5, n_s), rng.integers(170, 250, n_s)
    n_bins = max(1, int(round(S / (TILE_PX * cfg.texel_m))))
    discs = Discs.binned(np.concatenate([pos, lpos, spos]), np.concatenate([radii, lrad, srad]),
                         np.concatenate([vals, lval, sval]).astype(np.float64), S, n_bins)
    noise = _lattices(seed, "scene-noise", S, ((180.0, 22.0), (45.0, 14.0), (10.0, 9.0), (3.0, 7.0)))
    z2 = np.zeros((0, 2))
    return GroundPrimitives(centre, verts, reach, value, np.array(ra) if ra else z2, np.array(rb) if rb else z2,
                            np.array(rw), np.array(rv), discs, noise)


def _ground_painter(prim: GroundPrimitives, cfg: RenderedConfig, seed: int):
    S, tau0 = cfg.scene_size_m, cfg.texel_m

    def paint(level: int, ti: int, tj: int, n: int) -> np.ndarray:
        tau = tau0 * 2**level
        side = n * tau
        x0, y0 = tj * side, ti * side
        ctr = np.array([x0 + side / 2.0, y0 + side / 2.0])
        img = np.full((n, n), 110, np.uint8)
        # Patchwork of convex polygons (fields, lots, clearings): later ones overlap earlier ones.
        rel = _rel(prim.field_centre, ctr, S)
        sel = np.nonzero((np.abs(rel) <= side / 2.0 + prim.field_reach[:, None] + tau).all(axis=1))[0]
        pts = ((rel[sel, None, :] + prim.field_verts[sel] + side / 2.0) / tau - 0.5) * 16
        for p, v in zip(np.round(pts).astype(np.int32), prim.field_value[sel].tolist()):
            cv2.fillConvexPoly(img, p, int(v), cv2.LINE_AA, 4)
        # Multi-scale intensity variation inside the fields.
        img = np.clip(img.astype(np.float32) + _noise(prim.noise, x0, y0, tau, n), 0, 255).astype(np.uint8)
        # Roads (thinner than a texel: drawn one texel wide at the width-weighted grey).
        if len(prim.road_a):
            mid = 0.5 * (prim.road_a + prim.road_b)
            half = 0.5 * np.abs(prim.road_b - prim.road_a) + prim.road_width[:, None]
            rel = _rel(mid, ctr, S)
            for k in np.nonzero((np.abs(rel) <= side / 2.0 + half + tau).all(axis=1))[0]:
                d = prim.road_b[k] - prim.road_a[k]
                a = (rel[k] - d / 2.0 + side / 2.0) / tau - 0.5
                b = a + d / tau
                w = prim.road_width[k] / tau
                val = prim.road_value[k] if w >= 1 else 110.0 + (prim.road_value[k] - 110.0) * w
                cv2.line(img, tuple(np.round(a * 16).astype(int)), tuple(np.round(b * 16).astype(int)), float(val),
                         max(1, int(round(w))), cv2.LINE_AA, 4)
        _discs(img, prim.discs, prim.discs.near(x0, y0, side), x0, y0, tau, S)
        # Per-texel grain (the std of a box average of level-0 grain at this level).
        g = rng_for(seed, "scene-grain", level, ti, tj).normal(0.0, 5.0 / 2**level, (n, n)).astype(np.float32)
        return np.clip(img.astype(np.float32) + g + 0.5, 0, 255).astype(np.uint8)

    return paint


# ----------------------------------------------------------------------------- detail


def _detail_primitives(cfg: RenderedConfig, seed: int) -> DetailPrimitives:
    P = cfg.detail_period_m
    rng = rng_for(seed, "scene-detail")
    n_blobs = int(0.6 * P**2)
    pos = rng.uniform(0, P, (n_blobs, 2))
    n_bins = max(1, int(round(P / (TILE_PX * cfg.detail_texel_m))))
    discs = Discs.binned(pos, rng.uniform(0.06, 0.35, n_blobs), rng.integers(78, 178, n_blobs).astype(np.float64) - 128.0,
                         P, n_bins)
    return DetailPrimitives(discs, _lattices(seed, "scene-detail-noise", P, ((0.8, 10.0),)))


def _detail_painter(prim: DetailPrimitives, cfg: RenderedConfig, seed: int):
    """Zero-mean high-frequency detail (uint8 offset by 128): grass, pebbles. Its blobs are grey levels
    symmetric about 128 and its noise zero-mean, so it adds texture without shifting the base's tone."""
    P, tau0 = cfg.detail_period_m, cfg.detail_texel_m

    def paint(level: int, ti: int, tj: int, n: int) -> np.ndarray:
        tau = tau0 * 2**level
        side = n * tau
        x0, y0 = tj * side, ti * side
        img = np.full((n, n), 128, np.uint8)
        _discs(img, prim.discs, prim.discs.near(x0, y0, side), x0, y0, tau, P, offset=128.0)
        acc = img.astype(np.float32) + _noise(prim.noise, x0, y0, tau, n)
        acc += rng_for(seed, "scene-detail-grain", level, ti, tj).normal(0.0, 6.0 / 2**level, (n, n)).astype(np.float32)
        return (np.clip(acc, 8, 248) + 0.5).astype(np.uint8)

    return paint


# ----------------------------------------------------------------------------- terrain, buildings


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


def _facade_atlas(cfg: RenderedConfig, seed: int) -> tuple[np.ndarray, ...]:
    """Facade and roof texture atlas (4 levels): panels and windows over noise; faces take unique regions."""
    n = FACADE_PX
    rng = rng_for(seed, "scene-facades")
    img = np.full((n, n), 120, np.uint8)
    tau = cfg.texel_m
    m = int(6.0 * (n * tau / 32.0) ** 2)  # ~6 panels per 32 m square
    xy = rng.uniform(0, n, (m, 2))
    wh = rng.uniform(1.0, 5.0, (m, 2)) / tau
    vals = rng.integers(30, 230, m)
    for (x, y), (w, h), v in zip(np.round(xy * 16).astype(np.int64).tolist(), np.round(wh * 16).astype(np.int64).tolist(),
                                 vals.tolist()):
        cv2.rectangle(img, (x, y), (x + w, y + h), int(v), -1, cv2.LINE_AA, 4)
    acc = img.astype(np.float32) + 10.0 * _periodic_noise(rng, n, max(2, int(8.0 / tau)))
    acc += rng.normal(0.0, 4.0, (n, n)).astype(np.float32)
    levels = [np.clip(acc, 0, 255).astype(np.uint8)]
    for _ in range(3):
        levels.append(cv2.resize(levels[-1], (levels[-1].shape[1] // 2, levels[-1].shape[0] // 2),
                                 interpolation=cv2.INTER_AREA))
    return tuple(levels)


def _boxes(cfg: RenderedConfig, seed: int, height_of: "callable") -> Boxes:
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
    # Each face takes its own region of the facade atlas (offsets spread so few faces share texels).
    tex = rng.uniform(0, FACADE_PX - 2 * 30 / cfg.texel_m, (len(cxy_a), 5, 2))
    return Boxes(cxy_a, half_a, yaw_a, z_base, z_top, tex)


def build_scene(config: RenderedConfig, seed: int) -> Scene:
    """The scene of a scenario seed: vector primitives now, texture tiles on first use (deterministic)."""
    S = config.scene_size_m
    n0 = int(round(S / config.texel_m))
    nd = int(round(config.detail_period_m / config.detail_texel_m))
    for name, n, per, tau in (("scene_size_m / texel_m", n0, S, config.texel_m),
                              ("detail_period_m / detail_texel_m", nd, config.detail_period_m, config.detail_texel_m)):
        if abs(n * tau - per) > 1e-6 * per or n % TILE_PX:
            raise ValueError(f"{name} must be a whole multiple of {TILE_PX} texels (got {per / tau:g})")
    n_levels = 1
    while (n0 >> n_levels) >= 64 and (n0 >> n_levels) << n_levels == n0:
        n_levels += 1
    ground = TileSet(n0, n_levels, _ground_painter(_ground_primitives(config, seed), config, seed))
    detail = TileSet(nd, 2, _detail_painter(_detail_primitives(config, seed), config, seed))
    step, height = _terrain(config, seed)
    empty = Boxes(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 5, 2)))
    scene = Scene(S, config.texel_m, ground, config.detail_texel_m, config.detail_period_m, detail, step, height,
                  empty, _facade_atlas(config, seed))
    boxes = _boxes(config, seed, scene.terrain_height)
    log.debug("scene seed=%d: %d ground levels, %d buildings", seed, n_levels, len(boxes))
    return Scene(**{**scene.__dict__, "boxes": boxes})
