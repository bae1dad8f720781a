"""CPU renderer of the procedural scene: one grey image and depth buffer per camera pose.

Ground: rays are intersected with the terrain on a coarse pixel grid (fixed-point
iteration on the height field); the *inverse* ray parameter 1/s, the ground texel
coordinates, the mip level, the detail weight and the haze are computed there and
upsampled bilinearly (1/s is exactly affine in the pixel for flat ground; the texel
coordinates' perspective curvature over a 4-px cell is a few hundredths of a texel).
The ground texture is sampled with ``cv2.remap`` with trilinear blending between mip
levels chosen by the pixel footprint, each level from a mosaic of just the scene tiles
(:class:`uavrel.vision.scene.TileSet`) its pixels reach — tiles are painted on first
use, and a tile the view does not need is a constant grey in the mosaic, so the image
never depends on which tiles the process holds. A fine detail layer is added where the
footprint is small. Buildings: box faces are clipped at the near plane, projected and
z-buffered against the ground depth, textured from a facade atlas by the face's
homography: large faces one by one (``cv2.warpPerspective``), faces under 4096 px
together in one vectorised nearest-face pass (the same result), and faces under 1024 px
(far buildings) through an id buffer in painter's order among themselves (farthest box
first; only pixels two such faces share can differ from a full z-buffer), each pixel
still depth-tested against the ground and the larger faces. The z-buffer holds
*inverse* depth 1/z (0 = sky): over a plane it is affine in the pixel, so a face's depth
is one weighted sum. Haze fades everything to the sky colour at ``far_m``, so the far
cut-off (which differs per camera) never shows as an edge.

Cost (the bands and shortcuts that keep a 960x540 view near 30-40 ms of one core; figures in
docs/VISION.md): each level's weight and texel coordinates are upsampled from the coarse grid over
that level's row band only (each pixel lies in about two ground bands); a band whose weight is
exactly 1 skips the multiply; the detail layer is a float mosaic of texels minus 128 with its fade
folded into the level weights (one accumulate per level); a level sampled as a whole period has its
coordinates reduced into the period first, since ``cv2.remap`` takes a ~5x slower border path for
every pixel outside its source; the tiles a level needs come from per-sample level intervals
computed once per layer; face pixels are listed with ``cv2.findNonZero``.

Depth values are camera-frame z (m); ``inf`` marks sky. Image convention: pixel (u, v)
has its centre at integer coordinates, matching :meth:`uavrel.camera.Camera.project`.
"""

from __future__ import annotations

import cv2
import numpy as np

from uavrel.camera import Camera
from uavrel.lie import Pose
from uavrel.vision.config import RenderedConfig
from uavrel.vision.scene import DETAIL_ANGLE_RAD, Scene

#: Sky / haze grey level at the horizon and at the zenith.
SKY_HORIZON = 205.0
SKY_ZENITH = 170.0
#: Direction of the sun in the world (for wall shading), unit horizontal + elevation.
_SUN = np.array([0.55, 0.35, 0.76])
_SUN = _SUN / np.linalg.norm(_SUN)
#: Faces whose pixel bounding box is at most this are z-buffered together in one vectorised pass.
_SMALL_FACE_PX = 4096
#: Faces whose pixel bounding box is at most this are drawn in painter's order among themselves.
_TINY_FACE_PX = 1024


class Renderer:
    """Renders ``scene`` through ``camera``; precomputes the per-pixel ray grids once."""

    def __init__(self, scene: Scene, camera: Camera, config: RenderedConfig) -> None:
        self.scene, self.camera, self.cfg = scene, camera, config
        W, H = camera.width, camera.height
        self.X = ((np.arange(W, dtype=np.float64) - camera.cx) / camera.fx).astype(np.float32)
        self.Y = ((np.arange(H, dtype=np.float64) - camera.cy) / camera.fy).astype(np.float32)
        self.Xf, self.Yf = np.meshgrid(self.X, self.Y)
        self.norm_d = np.sqrt(self.Xf**2 + self.Yf**2 + 1.0).astype(np.float32)
        st = config.coarse_step_px
        if W % st or H % st:
            raise ValueError(f"image size {W}x{H} must be a multiple of coarse_step_px={st}")
        # Coarse samples sit where cv2.resize(INTER_LINEAR) puts its source samples, with one
        # extra sample beyond each border, so upsampling is exact bilinear interpolation.
        self.cX = ((((np.arange(-1, W // st + 1) + 0.5) * st - 0.5) - camera.cx) / camera.fx).astype(np.float32)[None, :]
        self.cY = ((((np.arange(-1, H // st + 1) + 0.5) * st - 0.5) - camera.cy) / camera.fy).astype(np.float32)[:, None]
        self.c_norm = np.sqrt(self.cX**2 + self.cY**2 + 1.0).astype(np.float32)
        self.step = st
        self.f_mean = float(np.sqrt(camera.fx * camera.fy))
        self._n_det = scene.detail.period_px
        self._inv_near = np.float32(1.0 / config.near_m)
        self._mask = np.zeros((camera.height, camera.width), np.uint8)
        self._ids = np.zeros((camera.height, camera.width), np.int32)

    def _up(self, a: np.ndarray, r0c: int = 0) -> np.ndarray:
        """Bilinear upsampling of coarse-grid rows ``r0c - 1`` .. end to full-resolution rows ``r0c*step`` .. H."""
        st = self.step
        a = a[r0c:]
        up = cv2.resize(a, (a.shape[1] * st, a.shape[0] * st), interpolation=cv2.INTER_LINEAR)
        return up[st : st + self.camera.height - r0c * st, st : st + self.camera.width]

    def _rows_for(self, R0: int, R1: int, n: int) -> tuple[int, int]:
        """The coarse rows rc0..rc1 that full-resolution rows R0..R1 interpolate (of a grid of n rows)."""
        st = self.step
        return max(R0 // st - 1, 0), min(R1 // st + 3, n)

    def _up_block(self, block: np.ndarray, rc0: int, R0: int, R1: int) -> np.ndarray:
        """Full-resolution rows R0..R1 (all columns) of :meth:`_up` of a coarse grid whose rows rc0.. (from
        :meth:`_rows_for`) are ``block``: equal to the same rows of the full upsampling (whole coarse rows,
        an integer scale: the same bilinear coefficients), at the cost of the rows needed only."""
        st = self.step
        up = cv2.resize(block, (block.shape[1] * st, block.shape[0] * st), interpolation=cv2.INTER_LINEAR)
        return up[st + R0 - rc0 * st : st + R1 - rc0 * st, st : st + self.camera.width]

    # ------------------------------------------------------------------ ground

    def _coarse(self, R: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """On the coarse grid: 1/s of the ray-terrain hit (0 = miss / too far), mip level, detail weight."""
        X, Y = self.cX, self.cY
        R = R.astype(np.float32)
        d = [R[k, 0] * X + (R[k, 1] * Y + R[k, 2]) for k in range(3)]
        dz = d[2]
        down = dz < -1e-6
        dz_safe = np.where(down, dz, np.float32(-1e-6))
        cz = np.float32(c[2])
        s = -cz / dz_safe
        for _ in range(self.cfg.terrain_iterations):
            x = np.float32(c[0]) + s * d[0]
            y = np.float32(c[1]) + s * d[1]
            mx, my = self.scene.height_coords(x, y)
            h = cv2.remap(self.scene.height, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
            s = (h - cz) / dz_safe
        ok = down & (s > 0) & (s * self.c_norm < self.cfg.far_m * 1.05)
        self._hit_c = ok
        self._ds_c = (s * d[0], s * d[1])  # ground hit minus camera position (m), for the texel rectangles
        w = np.where(ok, 1.0 / np.maximum(s, 1e-3), 0.0).astype(np.float32)
        self._w_c, self._dz_c = w, dz
        # Isotropic footprint (m/px): range x angular pixel size, stretched by grazing incidence.
        sin_e = np.clip(-dz / self.c_norm, 0.05, 1.0)
        fp = np.where(ok, s / (self.f_mean * self.c_norm) / np.sqrt(sin_e), 1e3).astype(np.float32)
        lvl = np.log2(np.maximum(fp, 1e-6) / self.scene.texel_m).astype(np.float32)
        f0, f1 = self.cfg.detail_fade_m
        wd = np.clip((f1 - fp) / max(f1 - f0, 1e-6), 0.0, 1.0).astype(np.float32)
        return w, lvl, wd

    @staticmethod
    def _any4(m: np.ndarray) -> np.ndarray:
        """Per coarse cell (between samples i, i+1 and j, j+1): any of its 4 corner samples."""
        return m[:-1, :-1] | m[1:, :-1] | m[:-1, 1:] | m[1:, 1:]

    def _cells(self, lvl_c: np.ndarray, weight_c: np.ndarray | None = None):
        """(cells, samples): ``cells(k)`` -> coarse cells where pyramid level k can carry weight (corner
        levels reaching into (k-1, k+1), some corner hitting the ground and, for the detail, some with
        detail weight); ``samples`` = (flat indices of the ground-hitting corner samples of any such
        cell, and per sample the level interval (lo, hi) of its adjacent cells), so that a sample is a
        corner of a level-k cell exactly when lo < k + 1 and hi > k - 1 (every adjacent cell's
        [min, max] holds the sample's own level, so the union of their intervals is one interval)."""
        cmin = np.minimum(np.minimum(lvl_c[:-1, :-1], lvl_c[1:, :-1]), np.minimum(lvl_c[:-1, 1:], lvl_c[1:, 1:]))
        cmax = np.maximum(np.maximum(lvl_c[:-1, :-1], lvl_c[1:, :-1]), np.maximum(lvl_c[:-1, 1:], lvl_c[1:, 1:]))
        base = self._any4(self._hit_c)
        if weight_c is not None:
            base &= self._any4(weight_c > 0)
        big = np.float32(1e9)
        cmin_b, cmax_b = np.where(base, cmin, big), np.where(base, cmax, -big)
        lo = np.full(lvl_c.shape, big, np.float32)
        hi = np.full(lvl_c.shape, -big, np.float32)
        for sl in ((slice(None, -1), slice(None, -1)), (slice(1, None), slice(None, -1)),
                   (slice(None, -1), slice(1, None)), (slice(1, None), slice(1, None))):
            np.minimum(lo[sl], cmin_b, out=lo[sl])
            np.maximum(hi[sl], cmax_b, out=hi[sl])
        idx = np.flatnonzero(self._hit_c & (lo <= hi))
        return (lambda k: base & (cmax > k - 1) & (cmin < k + 1)), (idx, lo.ravel()[idx], hi.ravel()[idx])

    def _band(self, cell: np.ndarray, r0: int) -> tuple[int, int, int, int] | None:
        """Pixel rectangle (rows relative to ``r0``: a, b; columns c0, c1) covering the given coarse cells."""
        st = self.step
        rows = np.nonzero(cell.any(axis=1))[0]
        if rows.size == 0:
            return None
        cols = np.nonzero(cell.any(axis=0))[0]
        # Cell i lies between coarse samples i and i+1, at full-res (i - 1 + 0.5)·st - 0.5 and (i + 0.5)·st - 0.5.
        a = max(int(np.floor((rows[0] - 0.5) * st - 0.5)), 0) - r0
        b = min(int(np.ceil((rows[-1] + 0.5) * st - 0.5)) + 1, self.camera.height) - r0
        c0 = max(int(np.floor((cols[0] - 0.5) * st - 0.5)), 0)
        c1 = min(int(np.ceil((cols[-1] + 0.5) * st - 0.5)) + 1, self.camera.width)
        a = max(a, 0)
        return (a, b, c0, c1) if b > a and c1 > c0 else None

    def _rect(self, uc: np.ndarray, vc: np.ndarray, samples: tuple, k: int, tiles) -> tuple | None:
        """Level-k texel rectangle (x0, y0, x1, y1, inclusive) that the pixels of the level-k cells sample,
        the set of (unwrapped) tile indices within it that they reach, and whether it is the whole period
        sampled with a wrapping border (a view spanning more than one period at this level).

        A pixel's level, weight and position interpolate its cell's corners, so the corners of the
        cells (those that hit the ground; ``samples`` from :meth:`_cells`) plus two texels for bilinear
        reach bound what it samples."""
        idx, lo, hi = samples
        m = (lo < np.float32(k + 1)) & (hi > np.float32(k - 1))
        if not m.any():
            return None
        sel = idx[m]
        period_px = tiles.period_px
        sc = 1.0 / 2**k
        u, v = uc.ravel()[sel] * sc + (0.5 * sc - 0.5), vc.ravel()[sel] * sc + (0.5 * sc - 0.5)
        x0, x1 = int(np.floor(u.min())) - 2, int(np.floor(u.max())) + 3
        y0, y1 = int(np.floor(v.min())) - 2, int(np.floor(v.max())) + 3
        P = period_px >> k
        n = tiles.tile_px(k)
        T = tiles.tiles_per_side(k)
        if x1 - x0 + 1 > P or y1 - y0 + 1 > P:
            # The view spans more than a period at this level (a wide view of the small detail period,
            # or the horizon at coarse levels): sample the whole period with a wrapping border.
            ti, tj = _reach_tiles(u, v, n, 0, 0, T, T, wrap=True)
            return 0, 0, P - 1, P - 1, frozenset(zip(ti.tolist(), tj.tolist())), True
        # The tiles this level really samples: those holding a sample's texel ± 2 (a coarse cell spans
        # a few texels of its own level, a tile 128), so a wide view does not paint its whole bounding box.
        tx0, ty0 = x0 // n, y0 // n
        ti, tj = _reach_tiles(u, v, n, tx0, ty0, x1 // n - tx0 + 1, y1 // n - ty0 + 1)
        return x0, y0, x1, y1, frozenset(zip((ti + ty0).tolist(), (tj + tx0).tolist())), False

    @staticmethod
    def _paint(tiles, rects: list) -> None:
        for k, rect in enumerate(rects):
            if rect is not None:
                T = tiles.tiles_per_side(k)
                for i, j in rect[4]:  # (unwrapped, or wrapped in whole-period mode)
                    tiles.tile(k, i % T, j % T)

    def paint_tiles(self, T_wb: Pose) -> int:
        """Paint (and keep) the scene tiles a view from T_wb samples, without rendering it: what a UAV
        pays on first seeing an area. Returns the number of tiles painted now."""
        T_wc = T_wb.compose(self.camera.T_bc)
        before = len(self.scene.ground.tiles) + len(self.scene.detail.tiles)
        self._ground(np.asarray(T_wc.R, float), np.asarray(T_wc.t, float).copy(), paint_only=True)
        return len(self.scene.ground.tiles) + len(self.scene.detail.tiles) - before

    def _pyramid(self, tiles, out: np.ndarray, uc: np.ndarray, vc: np.ndarray, lvl_c: np.ndarray, row0: int,
                 bands: list[tuple[int, int, int, int] | None], rects: list, gain_c: np.ndarray | None = None,
                 offset: float = 0.0) -> None:
        """Add to ``out`` (full rows from ``row0``) the trilinear sample of a tiled pyramid, times the
        gain ``gain_c`` (coarse grid; 1 without), of texels minus ``offset``. Level k's weight
        max(0, 1 - |lvl - k|) · gain and its texel coordinates (from the level-0 ones ``uc``, ``vc``) are
        taken on the coarse grid (``lvl_c`` already clipped to the levels) and upsampled over its band
        only — still a partition of unity. Each level is sampled from a mosaic of just the tiles its
        rectangle needs; a band whose weight is exactly 1 (a level clipped to the end of the pyramid)
        is added without the multiply."""
        st = self.step
        for k, (band, rect) in enumerate(zip(bands, rects)):
            if band is None or rect is None:
                continue
            r0, r1, c0, c1 = band
            R0, R1 = row0 + r0, row0 + r1
            # Only the coarse rows the band interpolates.
            rc0, rc1 = self._rows_for(R0, R1, lvl_c.shape[0])
            w_c = np.maximum(1.0 - np.abs(lvl_c[rc0:rc1] - np.float32(k)), 0.0).astype(np.float32)
            if gain_c is not None:
                w_c *= gain_c[rc0:rc1]
            cc0 = max(c0 // st - 1, 0)
            ones = bool((w_c[:, cc0 : c1 // st + 3] == 1.0).all())
            tex, ox, oy = tiles.mosaic(k, *rect[:5])
            if offset:
                tex = cv2.subtract(tex, offset, dtype=cv2.CV_32F)
            sc = np.float32(1.0 / 2**k)
            mx = self._up_block(uc[rc0:rc1] * sc + np.float32(0.5 * sc - 0.5 - ox), rc0, R0, R1)[:, c0:c1]
            my = self._up_block(vc[rc0:rc1] * sc + np.float32(0.5 * sc - 0.5 - oy), rc0, R0, R1)[:, c0:c1]
            if rect[5]:
                # Whole period: coordinates reduced into it (exact for a power-of-two period), since
                # cv2.remap takes its ~5x slower border path for every pixel outside the source; the
                # wrapping border still serves the last texel column / row.
                P = np.float32(tex.shape[1])
                q = np.empty_like(mx)
                for m in (mx, my):
                    np.multiply(m, np.float32(1.0) / P, out=q)
                    np.floor(q, out=q)
                    q *= P
                    m -= q
            border = cv2.BORDER_WRAP if rect[5] else cv2.BORDER_REPLICATE
            t = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=border)
            o = out[r0:r1, c0:c1]
            if ones:
                cv2.add(o, t, dst=o, dtype=cv2.CV_32F)
            elif t.dtype == np.float32:
                cv2.accumulateProduct(t, self._up_block(w_c, rc0, R0, R1)[:, c0:c1], o)
            else:
                cv2.add(o, cv2.multiply(t, self._up_block(w_c, rc0, R0, R1)[:, c0:c1], dtype=cv2.CV_32F), dst=o)

    def _ground(self, R: np.ndarray, c: np.ndarray, paint_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Ground image and *inverse* depth (1/z, 0 = sky): z-tests of the boxes compare 1/z, which
        is affine in the pixel over a plane, so a face's test costs one weighted sum."""
        W, H = self.camera.width, self.camera.height
        img = np.zeros((H, W), np.float32)
        idepth = np.zeros((H, W), np.float32)
        w_c, lvl_c, wd_c = self._coarse(R, c)
        rows_c = np.nonzero((w_c > 0).any(axis=1))[0]
        if rows_c.size == 0:
            return img, idepth
        st = self.step
        # Coarse row index i (0 = the extra row above the image) covers full rows < (i + 0.5)·st.
        r0c = max(0, int(rows_c[0]) - 1)
        r0 = r0c * st
        w = self._up(w_c, r0c)
        # 1/z where it exceeds the far cut-off, 0 (sky) elsewhere: w itself or 0, in one thresholding pass.
        cv2.threshold(w, float(np.float32(1.0 / (self.cfg.far_m * 1.05))), 0.0, cv2.THRESH_TOZERO, dst=idepth[r0:])
        S, tau = self.scene.size_m, self.scene.texel_m
        # Level-0 texel coordinates m = (c + s d + S/2)/tau - 0.5 on the coarse grid (misses: the camera's
        # own position), bilinearly upsampled: over a 4-px cell the perspective curvature of m is a few
        # hundredths of a texel at the texel's own mip level, far below what the bilinear texture lookup
        # resolves, and it saves the per-pixel division.
        dx_c, dy_c = self._ds_c
        hit_c = self._hit_c
        cx0, cy0 = float((c[0] + S / 2) / tau - 0.5), float((c[1] + S / 2) / tau - 0.5)
        uc = np.where(hit_c, dx_c / tau + cx0, cx0).astype(np.float32)
        vc = np.where(hit_c, dy_c / tau + cy0, cy0).astype(np.float32)
        nl = self.scene.n_levels
        lvl_cc = np.clip(lvl_c, 0.0, nl - 1.0)
        # Full rows influenced by coarse row i: [(i - 1.5)·st, (i + 0.5)·st) -> per-level row bands.
        cells, samples = self._cells(lvl_cc)
        cell_k = [cells(k) for k in range(nl)]
        bands = [self._band(cell_k[k], r0) for k in range(nl)]
        rects = [self._rect(uc, vc, samples, k, self.scene.ground) for k in range(nl)]
        if paint_only:
            self._paint(self.scene.ground, rects)
        else:
            self._pyramid(self.scene.ground, img[r0:], uc, vc, lvl_cc, r0, bands, rects)
        rows_d = np.nonzero((wd_c > 0).any(axis=1))[0]
        if rows_d.size:
            rdc = max(r0c, int(rows_d[0]) - 1)
            rd0 = rdc * st
            td = self.scene.detail_texel_m
            ca, sa = np.cos(DETAIL_ANGLE_RAD), np.sin(DETAIL_ANGLE_RAD)
            # Detail coords of world (x, y) rotated by the detail angle; constant part reduced mod the period.
            cr = np.array([[ca, -sa], [sa, ca]]) @ c[:2]
            off = np.mod((cr + self.scene.detail_period_m / 2) / td, self._n_det) - 0.5
            nd = self.scene.n_detail_levels
            # Per-level row bands as for the ground texture (the fine level is often not needed at all).
            lvl_dc = np.clip(lvl_cc + np.float32(np.log2(tau / td)), 0.0, nd - 1.0)
            udc = np.where(hit_c, (ca * dx_c - sa * dy_c) / td + float(off[0]), float(off[0])).astype(np.float32)
            vdc = np.where(hit_c, (sa * dx_c + ca * dy_c) / td + float(off[1]), float(off[1])).astype(np.float32)
            cells_d, samples_d = self._cells(lvl_dc, wd_c)
            cell_d = [cells_d(k) for k in range(nd)]
            rects_d = [self._rect(udc, vdc, samples_d, k, self.scene.detail) for k in range(nd)]
            if paint_only:
                self._paint(self.scene.detail, rects_d)
                return img, idepth
            # The detail is zero-mean about 128: its texels minus 128, weighted by the detail weight
            # (folded into the level weights on the coarse grid), are added to the ground.
            self._pyramid(self.scene.detail, img[rd0:], udc, vdc, lvl_dc, rd0,
                          [self._band(cell_d[k], rd0) for k in range(nd)], rects_d, gain_c=wd_c, offset=128.0)
        return img, idepth

    # ------------------------------------------------------------------ boxes

    def _boxes(self, img: np.ndarray, idepth: np.ndarray, R: np.ndarray, c: np.ndarray) -> None:
        b = self.scene.boxes
        if len(b) == 0:
            return
        cam, near, S = self.camera, self.cfg.near_m, self.scene.size_m
        rel = (b.centre_xy - c[:2] + S / 2) % S - S / 2
        rad = np.hypot(b.half_xy[:, 0], b.half_xy[:, 1])
        zmid = 0.5 * (b.z_base + b.z_top)
        rad3 = np.sqrt(rad**2 + (0.5 * (b.z_top - b.z_base)) ** 2)
        pc = np.column_stack([rel, zmid - c[2]]) @ R  # camera-frame centres
        tx, ty = cam.width / (2 * cam.fx), cam.height / (2 * cam.fy)
        zz = pc[:, 2] + rad3
        keep = (
            (zz > near)
            & (np.abs(pc[:, 0]) - rad3 * 1.5 < zz * tx)
            & (np.abs(pc[:, 1]) - rad3 * 1.5 < zz * ty)
            & (np.linalg.norm(pc, axis=1) - rad3 < self.cfg.far_m)
        )
        idx = np.nonzero(keep)[0]
        if idx.size == 0:
            return
        m = idx.size
        ca, sa = np.cos(b.yaw[idx]), np.sin(b.yaw[idx])
        ex = np.stack([ca, sa, np.zeros(m)], 1)
        ey = np.stack([-sa, ca, np.zeros(m)], 1)
        hx, hy = b.half_xy[idx, 0:1], b.half_xy[idx, 1:2]
        ctr = np.column_stack([rel[idx] + c[:2], np.zeros(m)])
        signs = ((-1, -1), (1, -1), (1, 1), (-1, 1))
        foot = np.stack([ctr + sx * hx * ex + sy * hy * ey for sx, sy in signs], 1)  # (m,4,3)
        z0, z1 = b.z_base[idx], b.z_top[idx]
        lo = foot.copy(); lo[:, :, 2] = z0[:, None]
        hi = foot.copy(); hi[:, :, 2] = z1[:, None]
        # Faces: roof (hi 0..3), walls i: lo_i, lo_i+1, hi_i+1, hi_i ; origin, edge a, edge b.
        org = [hi[:, 0]] + [lo[:, i] for i in range(4)]
        ea = [hi[:, 1] - hi[:, 0]] + [lo[:, (i + 1) % 4] - lo[:, i] for i in range(4)]
        eb = [hi[:, 3] - hi[:, 0]] + [hi[:, i] - lo[:, i] for i in range(4)]
        org, ea, eb = np.stack(org, 1), np.stack(ea, 1), np.stack(eb, 1)  # (m,5,3)
        nrm = np.cross(ea, eb)
        nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
        centre = org + 0.5 * (ea + eb)
        front = np.einsum("mfk,mfk->mf", nrm, c - centre) > 0
        bi, fi = np.nonzero(front)
        if bi.size == 0:
            return
        org, ea, eb, nrm = org[bi, fi], ea[bi, fi], eb[bi, fi], nrm[bi, fi]
        quads = np.stack([org, org + ea, org + ea + eb, org + eb], 1)  # (F,4,3)
        qc = (quads - c) @ R
        # Texture homographies, batched: face coords (a, b) in metres -> image; image -> texture.
        ua = ea / np.linalg.norm(ea, axis=1, keepdims=True)
        ub = eb / np.linalg.norm(eb, axis=1, keepdims=True)
        oc = (org - c) @ R
        M = cam.K @ np.stack([ua @ R, ub @ R, oc], axis=2)
        det = np.linalg.det(M)
        good = np.abs(det) > 1e-12
        Minv = np.zeros_like(M)
        Minv[good] = np.linalg.inv(M[good])
        zc = np.maximum(qc[:, :, 2].mean(axis=1), near)
        lvl = np.clip(np.round(np.log2(zc / self.f_mean / self.scene.texel_m)), 0, 3).astype(int)
        tau = self.scene.texel_m * 2.0**lvl
        to = b.tex_origin_px[idx][bi, fi] / (2.0**lvl)[:, None] - 0.5
        T = np.zeros((len(bi), 3, 3))
        T[:, 0, 0] = T[:, 1, 1] = 1.0 / tau
        T[:, 0, 2], T[:, 1, 2], T[:, 2, 2] = to[:, 0], to[:, 1], 1.0
        Hm = T @ Minv
        n_c = nrm @ R
        d_c = np.einsum("fk,fk->f", n_c, oc)
        # Inverse depth over the face plane n.p = d along pixel ray (X, Y, 1): 1/z = n.(X, Y, 1) / d.
        with np.errstate(divide="ignore", invalid="ignore"):
            iz_coef = n_c / d_c[:, None]
        shade = np.where(fi == 0, 0.55, 0.45 + 0.4 * np.clip(nrm @ _SUN, 0.0, 1.0))
        offset = np.where(fi == 0, 95.0, 0.0)
        # Projected corners and pixel bounding boxes of every face in front of the near plane, at once.
        front_all = qc[:, :, 2].min(axis=1) >= near
        zq = np.where(front_all[:, None], qc[:, :, 2], 1.0)
        uq = cam.fx * qc[:, :, 0] / zq + cam.cx
        vq = cam.fy * qc[:, :, 1] / zq + cam.cy
        bx0 = np.maximum(np.floor(uq.min(axis=1)), 0).astype(int)
        by0 = np.maximum(np.floor(vq.min(axis=1)), 0).astype(int)
        bx1 = np.minimum(np.floor(uq.max(axis=1)) + 2, cam.width).astype(int)
        by1 = np.minimum(np.floor(vq.max(axis=1)) + 2, cam.height).astype(int)
        on_screen = ~front_all | ((bx1 > bx0) & (by1 > by0))
        uv_all = np.stack([uq, vq], axis=2)
        p16_all = np.rint(np.where(np.isfinite(uv_all), uv_all, 0.0) * 16).clip(-2**26, 2**26).astype(np.int32)
        order = np.argsort(-np.linalg.norm(pc[idx[bi]], axis=1), kind="stable")  # far boxes first (only for ties)
        small: list[tuple[int, np.ndarray, tuple[int, int, int, int]]] = []  # (face, corners, pixel box)
        tiny: list[tuple[int, np.ndarray, tuple[int, int, int, int]]] = []
        cand = order[(good & on_screen & np.isfinite(iz_coef).all(axis=1))[order]]
        boxes = np.stack([bx0, by0, bx1, by1], 1)[cand].tolist()  # Python ints: cheap per-face access
        for k, in_front, box in zip(cand.tolist(), front_all[cand].tolist(), boxes):
            if in_front:
                uv, box = uv_all[k], tuple(box)
                p16 = p16_all[k]
            else:
                uv, box = self._clipped(qc[k])
                if uv is None:
                    continue
                p16 = np.rint(uv * 16).astype(np.int32)
            x0, y0, x1, y1 = box
            if (x1 - x0) * (y1 - y0) <= _TINY_FACE_PX:
                tiny.append((k, p16, box))
            elif (x1 - x0) * (y1 - y0) <= _SMALL_FACE_PX:
                small.append((k, p16, box))
            else:
                self._face(img, idepth, uv, box, Hm[k], iz_coef[k], int(lvl[k]), float(shade[k]), float(offset[k]))
        if small:
            self._small_faces(img, idepth, small, Hm, iz_coef, lvl, shade, offset)
        if tiny:
            self._tiny_faces(img, idepth, tiny, Hm, iz_coef, lvl, shade, offset)

    def _shade(self, faces: list, k: np.ndarray, x: np.ndarray, y: np.ndarray, Hm: np.ndarray, lvl: np.ndarray,
               shade: np.ndarray, offset: np.ndarray) -> np.ndarray:
        """Grey values of face pixels: faces under 64 px flat-shaded (texture would alias), others from the atlas."""
        # Per face: -1 = flat-shaded, else its atlas level; then one gather per pixel.
        cls = np.full(len(shade), -1, np.int64)
        fidx = np.fromiter((f[0] for f in faces), np.int64, len(faces))
        box = np.array([f[2] for f in faces], np.int64).reshape(-1, 4)
        cls[fidx] = np.where((box[:, 2] - box[:, 0]) * (box[:, 3] - box[:, 1]) <= 64, -1, lvl[fidx])
        shade32, offset32 = shade.astype(np.float32), offset.astype(np.float32)
        ck = cls[k]
        val = (shade32[k] * np.float32(120.0) + offset32[k])  # flat shading; textured pixels overwritten
        H9 = Hm.reshape(-1, 9)
        for lv in np.nonzero(np.bincount(ck + 1, minlength=5)[1:])[0]:
            sel = np.flatnonzero(ck == lv)
            ks = k[sel]
            H = np.take(H9, ks, axis=0)
            xf, yf = x[sel].astype(np.float64), y[sel].astype(np.float64)
            den = H[:, 6] * xf + H[:, 7] * yf + H[:, 8]
            mu = ((H[:, 0] * xf + H[:, 1] * yf + H[:, 2]) / den).astype(np.float32)
            mv = ((H[:, 3] * xf + H[:, 4] * yf + H[:, 5]) / den).astype(np.float32)
            tex = _remap_points(self.scene.facade[int(lv)], mu, mv, cv2.BORDER_REFLECT)
            val[sel] = tex * shade32[ks] + offset32[ks]
        return val

    def _small_faces(self, img: np.ndarray, idepth: np.ndarray, faces: list, Hm: np.ndarray, iz_coef: np.ndarray,
                     lvl: np.ndarray, shade: np.ndarray, offset: np.ndarray) -> None:
        """Z-buffer many small faces at once: rasterise each one's pixels, then resolve every pixel's nearest
        face (largest 1/z) in one vectorised pass — the same result as drawing them one by one."""
        ys, xs, ks = [], [], []
        for k, p16, (x0, y0, x1, y1) in faces:
            mask = self._mask_buf(y1 - y0, x1 - x0)
            cv2.fillConvexPoly(mask, p16 - np.int32(16) * np.array([x0, y0], np.int32), 1, cv2.LINE_8, 4)
            yy, xx = _nonzero(mask)
            ys.append(yy + y0); xs.append(xx + x0); ks.append(np.full(len(yy), k))
        y, x, k = np.concatenate(ys), np.concatenate(xs), np.concatenate(ks)
        iz = (iz_coef[k, 0] * self.X[x] + iz_coef[k, 1] * self.Y[y] + iz_coef[k, 2]).astype(np.float32)
        ok = (iz > idepth[y, x]) & (iz < self._inv_near)
        y, x, k, iz = y[ok], x[ok], k[ok], iz[ok]
        if not len(k):
            return
        W = self.camera.width
        flat = y * W + x
        # Most pixels are covered by one face; only where faces overlap is the nearest one searched.
        shared = np.bincount(flat, minlength=self.camera.height * W)[flat] > 1
        if shared.any():
            fs, izs = flat[shared], iz[shared]
            order = np.lexsort((-izs, fs))  # per pixel, nearest first (ties: first in draw order)
            first = order[np.r_[True, fs[order][1:] != fs[order][:-1]]]
            keep = ~shared
            keep[np.nonzero(shared)[0][first]] = True
            y, x, k, iz = y[keep], x[keep], k[keep], iz[keep]
        img[y, x] = self._shade(faces, k, x, y, Hm, lvl, shade, offset)
        idepth[y, x] = iz
        self._box_px.append((y, x))

    def _tiny_faces(self, img: np.ndarray, idepth: np.ndarray, faces: list, Hm: np.ndarray, iz_coef: np.ndarray,
                    lvl: np.ndarray, shade: np.ndarray, offset: np.ndarray) -> None:
        """Faces of a few pixels (far buildings): drawn farthest box first into an id buffer, then each pixel
        depth-tested against the ground and the larger faces. Among themselves tiny faces are ordered by
        their box's distance (painter's order), an approximation only at pixels two tiny faces share."""
        ids = self._ids
        xa, ya = min(f[2][0] for f in faces), min(f[2][1] for f in faces)
        xb, yb = max(f[2][2] for f in faces), max(f[2][3] for f in faces)
        sub = ids[ya:yb, xa:xb]
        sub[:] = 0
        for k, p16, _ in faces:
            cv2.fillConvexPoly(ids, p16, int(k) + 1, cv2.LINE_8, 4)  # 0 = no face
        yy, xx = _nonzero((sub > 0).view(np.uint8))
        k = sub[yy, xx] - 1
        y, x = yy + ya, xx + xa
        iz = (iz_coef[k, 0] * self.X[x] + iz_coef[k, 1] * self.Y[y] + iz_coef[k, 2]).astype(np.float32)
        ok = (iz > idepth[y, x]) & (iz < self._inv_near)
        y, x, k, iz = y[ok], x[ok], k[ok], iz[ok]
        img[y, x] = self._shade(faces, k, x, y, Hm, lvl, shade, offset)
        idepth[y, x] = iz
        self._box_px.append((y, x))

    def _clipped(self, qc: np.ndarray) -> tuple[np.ndarray | None, tuple[int, int, int, int]]:
        """Projected corners and bounding box of a face crossing the near plane, after clipping it."""
        cam = self.camera
        poly = _clip_near(qc, self.cfg.near_m)
        if len(poly) < 3:
            return None, (0, 0, 0, 0)
        u = cam.fx * poly[:, 0] / poly[:, 2] + cam.cx
        v = cam.fy * poly[:, 1] / poly[:, 2] + cam.cy
        x0, y0 = max(int(np.floor(u.min())), 0), max(int(np.floor(v.min())), 0)
        x1, y1 = min(int(np.floor(u.max())) + 2, cam.width), min(int(np.floor(v.max())) + 2, cam.height)
        if x1 <= x0 or y1 <= y0:
            return None, (0, 0, 0, 0)
        return np.column_stack([u, v]), (x0, y0, x1, y1)

    def _face(self, img: np.ndarray, idepth: np.ndarray, uv: np.ndarray, box: tuple[int, int, int, int],
              Hm: np.ndarray, iz_coef: np.ndarray, lvl: int, shade: float, offset: float) -> None:
        """Draw one convex face (projected corners ``uv``) z-buffered; ``Hm`` maps image pixels to texture pixels."""
        x0, y0, x1, y1 = box
        bw, bh = x1 - x0, y1 - y0
        mask = self._mask_buf(bh, bw)
        cv2.fillConvexPoly(mask, np.rint((uv - (x0, y0)) * 16).astype(np.int32), 1, cv2.LINE_8, 4)
        iz = cv2.addWeighted(self.Xf[y0:y1, x0:x1], float(iz_coef[0]), self.Yf[y0:y1, x0:x1], float(iz_coef[1]),
                             float(iz_coef[2]))
        sub_i = idepth[y0:y1, x0:x1]
        vis = iz > sub_i
        vis &= iz < self._inv_near
        vis &= mask.view(bool)
        if not vis.any():
            return
        sub = img[y0:y1, x0:x1]
        if bw * bh <= 64:
            np.copyto(sub, np.float32(shade * 120.0 + offset), where=vis)
        else:
            Tr = np.array([[1.0, 0, x0], [0, 1.0, y0], [0, 0, 1]])
            tex = cv2.warpPerspective(self.scene.facade[lvl], Hm @ Tr, (bw, bh),
                                      flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT)
            np.copyto(sub, cv2.addWeighted(tex, shade, tex, 0.0, offset, dtype=cv2.CV_32F), where=vis)
        np.copyto(sub_i, iz, where=vis)
        yy, xx = _nonzero(vis.view(np.uint8))
        self._box_px.append((yy + y0, xx + x0))

    def _mask_buf(self, h: int, w: int) -> np.ndarray:
        """A zeroed (h, w) uint8 view of a reused buffer (faces are drawn one at a time)."""
        buf = self._mask
        if buf.shape[0] < h or buf.shape[1] < w:
            buf = self._mask = np.zeros((max(h, buf.shape[0]), max(w, buf.shape[1])), np.uint8)
        m = buf[:h, :w]
        m[:] = 0
        return m

    # ------------------------------------------------------------------ public

    def _haze_weight(self, rc: np.ndarray) -> np.ndarray:
        """Haze weight a = max(1 - exp(-r / haze), smoothstep((r - 0.7 far) / (0.3 far))) of the range r
        (m, capped at far: sky has 1/z = 0 -> r = far -> a = 1)."""
        far = self.cfg.far_m
        rc = np.minimum(rc, far)
        t = np.clip(rc / (0.3 * far) - 0.7 / 0.3, 0.0, 1.0)
        return np.maximum(1.0 - np.exp(-rc / self.cfg.haze_m), t * t * (3.0 - 2.0 * t)).astype(np.float32)

    def render_float(self, T_wb: Pose, with_depth: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """(image float32 (H, W) in grey levels, not yet quantised; depth float32 (H, W) camera z in m,
        inf = sky, or None without ``with_depth``) of a UAV at T_wb. The front end applies exposure and
        noise before quantising."""
        T_wc = T_wb.compose(self.camera.T_bc)
        R, c = np.asarray(T_wc.R, float), np.asarray(T_wc.t, float).copy()
        img, idepth = self._ground(R, c)
        self._box_px: list[tuple[np.ndarray, np.ndarray]] = []  # (rows, cols) the boxes drew
        self._boxes(img, idepth, R, c)
        # Haze and sky vary slowly over the ground: out = img (1 - a) + a sky, with (1 - a) and a sky
        # computed on the coarse grid (range from its 1/z) and upsampled like the depth; pixels the
        # boxes changed get their exact haze (and sky colour, from their ray) below.
        with np.errstate(divide="ignore"):
            a_c = self._haze_weight(np.where(self._w_c > 0, self.c_norm / np.maximum(self._w_c, 1e-12), np.inf))
        sky_c = (np.maximum(self._dz_c / self.c_norm, 0.0) * (SKY_ZENITH - SKY_HORIZON) + SKY_HORIZON).astype(np.float32)
        keep, out = self._up(np.float32(1.0) - a_c), self._up(a_c * sky_c)
        if self._box_px:
            yb = np.concatenate([p[0] for p in self._box_px])
            xb = np.concatenate([p[1] for p in self._box_px])
            nd = self.norm_d[yb, xb]
            a_b = self._haze_weight(nd / idepth[yb, xb])
            Rf = R.astype(np.float32)
            dz = Rf[2, 0] * self.X[xb] + Rf[2, 1] * self.Y[yb] + Rf[2, 2]
            sky_b = np.maximum(dz / nd, 0.0) * np.float32(SKY_ZENITH - SKY_HORIZON) + np.float32(SKY_HORIZON)
            keep[yb, xb] = np.float32(1.0) - a_b
            out[yb, xb] = a_b * sky_b
        cv2.accumulateProduct(img, keep, out)
        if not with_depth:
            return out, None
        with np.errstate(divide="ignore"):
            depth = cv2.divide(1.0, idepth)
        depth[idepth <= 0] = np.inf
        return out, depth

    def render(self, T_wb: Pose) -> tuple[np.ndarray, np.ndarray]:
        """(image uint8 (H, W), depth float32 (H, W) camera z in m, inf = sky) of a UAV at T_wb."""
        out, depth = self.render_float(T_wb)
        return cv2.addWeighted(out, 1.0, out, 0.0, 0.0, dtype=cv2.CV_8U), depth


def _nonzero(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the non-zero pixels of a uint8 mask in row-major order, as np.nonzero, by
    cv2.findNonZero (a tenth of np.nonzero's time on a sparse image-sized int array)."""
    pts = cv2.findNonZero(mask)
    if pts is None:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    pts = pts.reshape(-1, 2)
    return pts[:, 1].astype(np.intp), pts[:, 0].astype(np.intp)


def _remap_points(tex: np.ndarray, u: np.ndarray, v: np.ndarray, border: int) -> np.ndarray:
    """Bilinear samples of ``tex`` at scattered points (float32 arrays), as float32; cv2.remap takes
    maps under 32767 columns, so the points go in rows of 1024."""
    n = len(u)
    rows = -(-n // 1024)
    mu = np.zeros(rows * 1024, np.float32)
    mv = np.zeros(rows * 1024, np.float32)
    mu[:n], mv[:n] = u, v
    out = cv2.remap(tex, mu.reshape(rows, 1024), mv.reshape(rows, 1024), cv2.INTER_LINEAR, borderMode=border)
    return out.ravel()[:n].astype(np.float32)


def _clip_near(pts: np.ndarray, near: float) -> np.ndarray:
    """Sutherland–Hodgman clip of a convex camera-frame polygon to z >= near."""
    out = []
    n = len(pts)
    for i in range(n):
        p, q = pts[i], pts[(i + 1) % n]
        pin, qin = p[2] >= near, q[2] >= near
        if pin:
            out.append(p)
        if pin != qin:
            t = (near - p[2]) / (q[2] - p[2])
            out.append(p + t * (q - p))
    return np.array(out) if out else np.zeros((0, 3))


def _reach_tiles(u: np.ndarray, v: np.ndarray, n: int, tx0: int, ty0: int, gw: int, gh: int,
                 wrap: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Tiles (rows, cols relative to ty0, tx0) of side ``n`` texels holding some sample's texel ± 2 (the
    four corners of its bilinear reach) on a gh x gw tile grid; with ``wrap`` the grid is the whole
    period and the indices wrap. Most samples lie in one tile with their whole reach, so only those
    near a tile edge mark the other corners."""
    ua = np.floor((u - 2.0) / n).astype(np.int32) - tx0
    ub = np.floor((u + 2.0) / n).astype(np.int32) - tx0
    va = np.floor((v - 2.0) / n).astype(np.int32) - ty0
    vb = np.floor((v + 2.0) / n).astype(np.int32) - ty0
    if wrap:
        ua %= gw; ub %= gw; va %= gh; vb %= gh
    grid = np.zeros(gh * gw, bool)
    va *= gw
    vb *= gw
    grid[va + ua] = True
    edge = np.flatnonzero((ua != ub) | (va != vb))
    if edge.size:
        ua, ub, va, vb = ua[edge], ub[edge], va[edge], vb[edge]
        grid[va + ub] = True
        grid[vb + ua] = True
        grid[vb + ub] = True
    return np.divmod(np.flatnonzero(grid), gw)
