from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from uavrel.sensors.frontend import Features, quantise_keypoints
from uavrel.vision.codec import decode_features, encode_features, raw_size_bytes


def _features(n: int, seed: int, sort: bool) -> Features:
    rng = np.random.default_rng(seed)
    uv = quantise_keypoints(rng.uniform([0, 0], [960, 540], (n, 2)))
    if sort:
        uv = uv[np.lexsort((uv[:, 0], uv[:, 1]))]
    return Features(uv, rng.integers(0, 256, (n, 32), dtype=np.uint8))


@pytest.mark.parametrize("sort", [True, False])
@pytest.mark.parametrize("n", [0, 1, 7, 1000])
def test_round_trip_is_exact(n: int, sort: bool) -> None:
    f = _features(n, n, sort)
    g = decode_features(encode_features(f))
    assert g.keypoints_px.dtype == np.float32 and g.descriptors.dtype == np.uint8
    assert np.array_equal(g.keypoints_px, f.keypoints_px)
    assert np.array_equal(g.descriptors, f.descriptors)


def test_sorted_form_is_smaller_than_raw() -> None:
    f = _features(1000, 1, True)
    blob = encode_features(f)
    assert len(blob) < raw_size_bytes(f)
    assert len(blob) < len(encode_features(_features(1000, 1, False)))


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_garbage_raises_value_error(data: bytes) -> None:
    with pytest.raises(ValueError):
        decode_features(data)


@settings(max_examples=100, deadline=None)
@given(st.integers(min_value=0, max_value=10_000), st.integers(min_value=0, max_value=255))
def test_corrupted_blob_never_crashes(pos: int, val: int) -> None:
    blob = bytearray(encode_features(_features(50, 2, True)))
    blob[pos % len(blob)] = val
    try:
        g = decode_features(bytes(blob))
    except ValueError:
        return
    assert g.keypoints_px.shape[1] == 2 and g.descriptors.shape[1] == 32


def test_truncated_blob_raises() -> None:
    blob = encode_features(_features(50, 3, True))
    for cut in (0, 5, 11, len(blob) // 2, len(blob) - 1):
        with pytest.raises(ValueError):
            decode_features(blob[:cut])
