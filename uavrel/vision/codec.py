"""Compression of features for Init_cmd (paper IV-C: the N_c part of O(Δ + N_c)).

Two wire formats; :func:`encode_features` writes the one ``Features.coder`` names, and
:func:`decode_features` reads either (the blob says which).

Format ``F2`` (coder ``"f2"``)::

    b"F2" | flags u8 | n u32 | len_kp u32 | keypoint block | descriptor block

* keypoints are on the :data:`KEYPOINT_STEP_PX` grid (1/8 px), so they are integers
  q = uv / step (u16 each). When the set is sorted by (v, u) — the ORB extractor emits
  it so — v is sent as LEB128 varints of the row deltas (mostly one byte) and u as
  u16; otherwise both as plain u16. The block is zlib-compressed (level 9).
* descriptors (n × 32 bytes of near-random bits) are sent raw, or zlib-compressed
  when that is smaller (flag bit 1) — ORB bits barely compress, so raw is the usual case.

An optional gravity vector (flag bit 4, 3 float32 after the header) rides along.

Format ``F3`` (coders ``"zlib"`` and ``"lzma"``)::

    b"F3" | flags u8 | coder u8 | n u32 | desc_bytes u8 | step_log2 u8 | len_kp u32 | [gravity] | keypoint block | descriptor block

* keypoints are on a grid of 2^-step_log2 px (step_log2 0..3: 1 px to 1/8 px), sorted by (v, u)
  (:mod:`uavrel.sensors.sendpolicy` sorts them): the row deltas as LEB128 varints, then the
  columns as u16, the block compressed by the coder (zlib level 9, or raw LZMA2 preset 9 with
  no container header). Unsorted keypoints are refused by the encoder.
* descriptors are ``desc_bytes`` (1-32) bytes each — fewer than 32 when the sending policy keeps a
  subset of the 256 ORB tests — raw, or zlib-compressed when that is smaller (flag bit 1).

The round trip is exact for features on the grid, in their order. Malformed input
raises ValueError, never anything else. Decoding is capped: at most :data:`MAX_FEATURES`
features, and each compressed block is inflated only up to what ``n`` features can hold (keypoints:
5 bytes each sorted, 4 unsorted; descriptors: their width), so a compression bomb is refused after
inflating at most that much.
"""

from __future__ import annotations

import lzma
import struct
import zlib

import numpy as np

from uavrel.sensors.frontend import KEYPOINT_STEP_PX, Features

_MAGIC = b"F2"
_SORTED = 1
_DESC_ZLIB = 2
_UP = 4          # a gravity vector (3 float32, body frame) follows the header
_UP_FMT = struct.Struct("<3f")
_HDR = struct.Struct("<2sBII")
_MAX_Q = 65535
#: Most features one blob may carry (encode and decode).
MAX_FEATURES = 1 << 16
_KP_SORTED_MAX = 5        # bytes per keypoint, sorted: a row delta <= 65535 is <= 3 varint bytes, u is 2
_KP_PLAIN = 4
_DESC = 32
#: Coders of format F3 and their codes on the wire.
F3_CODERS = {"zlib": 1, "lzma": 2}
_F3_MAGIC = b"F3"
_F3_HDR = struct.Struct("<2sBBIBBI")
_LZMA_FILTERS = [{"id": lzma.FILTER_LZMA2, "preset": 9}]
#: Every coder :func:`encode_features` knows.
CODERS = ("f2", *F3_CODERS)


def _inflate(data: bytes, limit: int, what: str) -> bytes:
    """zlib-decompress at most ``limit`` bytes; more (a bomb) or a truncated stream is refused."""
    d = zlib.decompressobj()
    out = d.decompress(data, limit + 1)
    if len(out) > limit or d.unconsumed_tail:
        raise ValueError(f"{what} inflates past its cap ({limit} bytes)")
    if not d.eof:
        raise ValueError(f"corrupt feature blob: truncated {what}")
    return out


def _unlzma(data: bytes, limit: int, what: str) -> bytes:
    """Raw-LZMA2-decompress at most ``limit`` bytes; more (a bomb) or a truncated stream is refused."""
    d = lzma.LZMADecompressor(lzma.FORMAT_RAW, filters=_LZMA_FILTERS)
    try:
        out = d.decompress(data, limit + 1)
    except lzma.LZMAError as exc:
        raise ValueError(f"corrupt feature blob: {what}: {exc}") from None
    if len(out) > limit:
        raise ValueError(f"{what} inflates past its cap ({limit} bytes)")
    if not d.eof or d.unused_data:
        raise ValueError(f"corrupt feature blob: truncated {what}")
    return out


def _varint_encode(vals: np.ndarray) -> bytes:
    out = bytearray()
    for v in vals.tolist():
        while v >= 0x80:
            out.append((v & 0x7F) | 0x80)
            v >>= 7
        out.append(v)
    return bytes(out)


def _varint_decode(buf: bytes, n: int) -> tuple[np.ndarray, int]:
    """The first ``n`` LEB128 varints of ``buf`` (each at most 5 bytes) and the offset after them.

    Vectorised: every receiver of an Init_cmd decodes its feature set, so a swarm runs this once
    per sender and receiver; the bytes of one varint are told apart by their high bit."""
    if n == 0:
        return np.empty(0, np.int64), 0
    a = np.frombuffer(buf, dtype=np.uint8)
    ends = np.flatnonzero(a < 0x80)
    if len(ends) < n:
        raise ValueError("truncated varint")
    ends = ends[:n]
    starts = np.empty(n, np.int64)
    starts[0] = 0
    starts[1:] = ends[:-1] + 1
    if int((ends - starts).max()) > 4:
        raise ValueError("truncated varint")
    a = a[: ends[-1] + 1].astype(np.int64)
    offset = np.arange(len(a), dtype=np.int64) - np.repeat(starts, ends - starts + 1)
    vals = np.add.reduceat((a & 0x7F) << (7 * offset), starts)
    return vals, int(ends[-1]) + 1


def encode_features(f: Features) -> bytes:
    """Features -> compressed bytes in the format of ``f.coder`` (exact for keypoints on its grid)."""
    if f.coder in F3_CODERS:
        return _encode_f3(f)
    if f.coder != "f2":
        raise ValueError(f"unknown feature coder {f.coder!r}")
    q = np.round(np.asarray(f.keypoints_px, np.float64) / KEYPOINT_STEP_PX)
    if q.size and (q.min() < 0 or q.max() > _MAX_Q):
        raise ValueError("keypoints outside the encodable range [0, 8191.875] px")
    q = q.astype(np.int64).reshape(-1, 2)
    n = len(q)
    if n > MAX_FEATURES:
        raise ValueError(f"more than {MAX_FEATURES} features")
    desc = np.ascontiguousarray(f.descriptors, dtype=np.uint8).reshape(n, 32).tobytes()
    flags = 0
    order = np.lexsort((q[:, 0], q[:, 1]))
    if n and np.array_equal(order, np.arange(n)):
        flags |= _SORTED
        dv = np.diff(q[:, 1], prepend=0)
        kp = _varint_encode(dv) + q[:, 0].astype("<u2").tobytes()
    else:
        kp = q.astype("<u2").tobytes()
    kp_z = zlib.compress(kp, 9)
    tail_flags, up, desc = _desc_and_up(f, desc)
    return _HDR.pack(_MAGIC, flags | tail_flags, n, len(kp_z)) + up + kp_z + desc


def _desc_and_up(f: Features, desc: bytes) -> tuple[int, bytes, bytes]:
    """What F2 and F3 share after the keypoints: the descriptor bytes, zlib'd where that is
    smaller, and the gravity vector if there is one; with the flags that say so."""
    flags = 0
    desc_z = zlib.compress(desc, 6)
    if len(desc_z) < len(desc):
        flags |= _DESC_ZLIB
        desc = desc_z
    up = b""
    if f.up_body is not None:
        flags |= _UP
        up = _UP_FMT.pack(*np.asarray(f.up_body, np.float32).tolist())
    return flags, up, desc


def _step_log2(f: Features) -> int:
    """The coarsest grid 2^-k px (k = 0..3) the keypoints lie on exactly."""
    uv = np.asarray(f.keypoints_px, np.float64)
    for k in range(4):
        q = uv * (1 << k)
        if np.array_equal(q, np.round(q)):
            return k
    raise ValueError("keypoints are not on the 1/8 px grid")


def _encode_f3(f: Features) -> bytes:
    n = len(f)
    if n > MAX_FEATURES:
        raise ValueError(f"more than {MAX_FEATURES} features")
    k = _step_log2(f) if n else 0
    q = np.round(np.asarray(f.keypoints_px, np.float64) * (1 << k)).astype(np.int64).reshape(-1, 2)
    if q.size and (q.min() < 0 or q.max() > _MAX_Q):
        raise ValueError("keypoints outside the encodable range")
    if n and not np.array_equal(np.lexsort((q[:, 0], q[:, 1])), np.arange(n)):
        raise ValueError("format F3 needs keypoints sorted by (v, u)")
    desc = np.ascontiguousarray(f.descriptors, dtype=np.uint8)
    width = desc.shape[1] if desc.ndim == 2 else 0
    if desc.shape != (n, width) or not 1 <= width <= _DESC:
        raise ValueError("descriptors must be (n, 1..32) bytes")
    kp = _varint_encode(np.diff(q[:, 1], prepend=0)) + q[:, 0].astype("<u2").tobytes()
    kp_z = zlib.compress(kp, 9) if f.coder == "zlib" else lzma.compress(kp, lzma.FORMAT_RAW, filters=_LZMA_FILTERS)
    flags, up, d = _desc_and_up(f, desc.tobytes())
    return _F3_HDR.pack(_F3_MAGIC, flags, F3_CODERS[f.coder], n, width, k, len(kp_z)) + up + kp_z + d


def _up_at(blob: bytes, start: int) -> np.ndarray:
    if len(blob) < start + _UP_FMT.size:
        raise ValueError("feature blob too short")
    up = np.array(_UP_FMT.unpack_from(blob, start), dtype=np.float32)
    if not np.all(np.isfinite(up)):
        raise ValueError("bad gravity vector")
    return up


def _decode_f3(blob: bytes) -> Features:
    if len(blob) < _F3_HDR.size:
        raise ValueError("feature blob too short")
    _, flags, code, n, width, k, len_kp = _F3_HDR.unpack_from(blob)
    coder = {v: c for c, v in F3_CODERS.items()}.get(code)
    if coder is None or flags & ~(_DESC_ZLIB | _UP) or not 1 <= width <= _DESC or k > 3:
        raise ValueError("not a feature blob")
    start = _F3_HDR.size
    up = None
    if flags & _UP:
        up = _up_at(blob, start)
        start += _UP_FMT.size
    if n > MAX_FEATURES or start + len_kp > len(blob):
        raise ValueError("feature blob header inconsistent")
    kp_z, desc = blob[start : start + len_kp], blob[start + len_kp :]
    try:
        cap = _KP_SORTED_MAX * n
        kp = _inflate(kp_z, cap, "keypoint block") if coder == "zlib" else _unlzma(kp_z, cap, "keypoint block")
        if flags & _DESC_ZLIB:
            desc = _inflate(desc, width * n, "descriptor block")
    except zlib.error as exc:
        raise ValueError(f"corrupt feature blob: {exc}") from exc
    if len(desc) != width * n:
        raise ValueError("descriptor block has the wrong length")
    dv, used = _varint_decode(kp, n)
    if len(kp) - used != 2 * n:
        raise ValueError("keypoint block has the wrong length")
    v = np.cumsum(dv)
    if v.size and v.max() > _MAX_Q:
        raise ValueError("keypoint row out of range")
    u = np.frombuffer(kp[used:], dtype="<u2").astype(np.int64)
    uv = (np.stack([u, v], axis=1).astype(np.float64) / (1 << k)).astype(np.float32).reshape(n, 2)
    d = np.frombuffer(desc, dtype=np.uint8).reshape(n, width).copy()
    return Features(uv, d, up, coder=coder)


def decode_features(blob: bytes) -> Features:
    """Inverse of :func:`encode_features` (either format); raises ValueError on malformed input."""
    if not isinstance(blob, (bytes, bytearray, memoryview)):
        raise ValueError("feature blob must be bytes")
    blob = bytes(blob)
    if blob[:2] == _F3_MAGIC:
        return _decode_f3(blob)
    if len(blob) < _HDR.size:
        raise ValueError("feature blob too short")
    magic, flags, n, len_kp = _HDR.unpack_from(blob)
    if magic != _MAGIC or flags & ~(_SORTED | _DESC_ZLIB | _UP):
        raise ValueError("not a feature blob")
    start = _HDR.size
    up = None
    if flags & _UP:
        if len(blob) < start + _UP_FMT.size:
            raise ValueError("feature blob too short")
        up = np.array(_UP_FMT.unpack_from(blob, start), dtype=np.float32)
        if not np.all(np.isfinite(up)):
            raise ValueError("bad gravity vector")
        start += _UP_FMT.size
    if n > MAX_FEATURES or start + len_kp > len(blob):
        raise ValueError("feature blob header inconsistent")
    try:
        kp = _inflate(blob[start : start + len_kp], (_KP_SORTED_MAX if flags & _SORTED else _KP_PLAIN) * n,
                      "keypoint block")
        desc = blob[start + len_kp :]
        if flags & _DESC_ZLIB:
            desc = _inflate(desc, _DESC * n, "descriptor block")
    except zlib.error as exc:
        raise ValueError(f"corrupt feature blob: {exc}") from exc
    if len(desc) != 32 * n:
        raise ValueError("descriptor block has the wrong length")
    if flags & _SORTED:
        dv, used = _varint_decode(kp, n)
        if len(kp) - used != 2 * n:
            raise ValueError("keypoint block has the wrong length")
        v = np.cumsum(dv)
        u = np.frombuffer(kp[used:], dtype="<u2").astype(np.int64)
        if v.size and v.max() > _MAX_Q:
            raise ValueError("keypoint row out of range")
        q = np.stack([u, v], axis=1)
    else:
        if len(kp) != 4 * n:
            raise ValueError("keypoint block has the wrong length")
        q = np.frombuffer(kp, dtype="<u2").astype(np.int64).reshape(n, 2)
    d = np.frombuffer(desc, dtype=np.uint8).reshape(n, 32).copy()
    return Features((q.astype(np.float64) * KEYPOINT_STEP_PX).astype(np.float32).reshape(n, 2), d, up)


def raw_size_bytes(f: Features) -> int:
    """Size of the uncompressed arrays (float32 keypoints + uint8 descriptors), for the ratio."""
    return int(f.keypoints_px.astype(np.float32).nbytes + f.descriptors.nbytes)
