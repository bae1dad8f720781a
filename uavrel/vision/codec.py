"""Compression of features for Init_cmd (paper IV-C: the N_c part of O(Δ + N_c)).

Wire format ``F2``::

    b"F2" | flags u8 | n u32 | len_kp u32 | keypoint block | descriptor block

* keypoints are on the :data:`KEYPOINT_STEP_PX` grid (1/8 px), so they are integers
  q = uv / step (u16 each). When the set is sorted by (v, u) — the ORB extractor emits
  it so — v is sent as LEB128 varints of the row deltas (mostly one byte) and u as
  u16; otherwise both as plain u16. The block is zlib-compressed (level 9).
* descriptors (n × 32 bytes of near-random bits) are sent raw, or zlib-compressed
  when that is smaller (flag bit 1) — ORB bits barely compress, so raw is the usual case.

An optional gravity vector (flag bit 4, 3 float32 after the header) rides along.
The round trip is exact for features on the grid, in their order. Malformed input
raises ValueError, never anything else. Decoding is capped: at most :data:`MAX_FEATURES`
features, and each zlib block is inflated only up to what ``n`` features can hold (keypoints:
5 bytes each sorted, 4 unsorted; descriptors: 32), so a compression bomb is refused after
inflating at most that much.
"""

from __future__ import annotations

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


def _inflate(data: bytes, limit: int, what: str) -> bytes:
    """zlib-decompress at most ``limit`` bytes; more (a bomb) or a truncated stream is refused."""
    d = zlib.decompressobj()
    out = d.decompress(data, limit + 1)
    if len(out) > limit or d.unconsumed_tail:
        raise ValueError(f"{what} inflates past its cap ({limit} bytes)")
    if not d.eof:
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
    vals = np.empty(n, np.int64)
    pos = 0
    for k in range(n):
        shift, v = 0, 0
        while True:
            if pos >= len(buf) or shift > 28:
                raise ValueError("truncated varint")
            b = buf[pos]
            pos += 1
            v |= (b & 0x7F) << shift
            shift += 7
            if b < 0x80:
                break
        vals[k] = v
    return vals, pos


def encode_features(f: Features) -> bytes:
    """Features -> compressed bytes (exact for keypoints on the wire grid)."""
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
    desc_z = zlib.compress(desc, 6)
    if len(desc_z) < len(desc):
        flags |= _DESC_ZLIB
        desc = desc_z
    up = b""
    if f.up_body is not None:
        flags |= _UP
        up = _UP_FMT.pack(*np.asarray(f.up_body, np.float32).tolist())
    return _HDR.pack(_MAGIC, flags, n, len(kp_z)) + up + kp_z + desc


def decode_features(blob: bytes) -> Features:
    """Inverse of :func:`encode_features`; raises ValueError on malformed input."""
    if not isinstance(blob, (bytes, bytearray, memoryview)):
        raise ValueError("feature blob must be bytes")
    blob = bytes(blob)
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
