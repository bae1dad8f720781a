"""Compression of features for Init_cmd: quantised keypoints + packed descriptors, zlib over the whole.

Round trip is exact for features on the :data:`KEYPOINT_STEP_PX` grid.
"""

from __future__ import annotations

import zlib

import numpy as np

from uavrel.sensors.frontend import KEYPOINT_STEP_PX, Features

_MAGIC = b"F1"


def encode_features(f: Features) -> bytes:
    """Features -> compressed bytes."""
    q = np.round(f.keypoints_px.astype(np.float64) / KEYPOINT_STEP_PX).astype("<u2")
    n = len(f)
    raw = n.to_bytes(4, "little") + q.tobytes() + np.ascontiguousarray(f.descriptors, dtype=np.uint8).tobytes()
    return _MAGIC + zlib.compress(raw, 6)


def decode_features(blob: bytes) -> Features:
    """Inverse of :func:`encode_features`; raises ValueError on malformed input."""
    if not isinstance(blob, (bytes, bytearray)) or blob[:2] != _MAGIC:
        raise ValueError("not a feature blob")
    try:
        raw = zlib.decompress(bytes(blob[2:]))
    except zlib.error as exc:
        raise ValueError(f"corrupt feature blob: {exc}") from exc
    n = int.from_bytes(raw[:4], "little")
    if len(raw) != 4 + n * 4 + n * 32:
        raise ValueError("feature blob has the wrong length")
    q = np.frombuffer(raw[4 : 4 + n * 4], dtype="<u2").reshape(n, 2)
    desc = np.frombuffer(raw[4 + n * 4 :], dtype=np.uint8).reshape(n, 32).copy()
    return Features((q.astype(np.float64) * KEYPOINT_STEP_PX).astype(np.float32), desc)


def raw_size_bytes(f: Features) -> int:
    """Size of the uncompressed arrays (float32 keypoints + uint8 descriptors), for the ratio."""
    return int(f.keypoints_px.astype(np.float32).nbytes + f.descriptors.nbytes)
