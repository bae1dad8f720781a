"""The sending policy (sensors.common_view feature options) and the codec's round trip under every option."""

from __future__ import annotations

import itertools
import lzma
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from uavrel.scenario import CommonViewConfig, ScenarioError, load_scenario
from uavrel.sensors.frontend import Features, quantise_keypoints
from uavrel.sensors.sendpolicy import features_to_match_own, features_to_send, strongest
from uavrel.vision.codec import CODERS, decode_features, encode_features

PAPER_20 = Path(__file__).resolve().parents[2] / "scenarios" / "paper-20.yaml"


def _extracted(n: int, seed: int) -> Features:
    """Features as a front end emits them: 1/8 px keypoints sorted by (v, u), responses, 32-byte descriptors."""
    rng = np.random.default_rng(seed)
    uv = quantise_keypoints(rng.uniform([0, 0], [960, 540], (n, 2)))
    uv = uv[np.lexsort((uv[:, 0], uv[:, 1]))]
    return Features(uv, rng.integers(0, 256, (n, 32), dtype=np.uint8), np.array([0.0, 0.1, 0.995], np.float32),
                    response=rng.uniform(0, 1, n).astype(np.float32))


def _options() -> list[dict]:
    out = []
    for budget, bits, order, step, coder in itertools.product(
            (0, 1, 300), (256, 128, 64, 8), ("pattern", "learned"), (0.125, 0.25, 0.5, 1.0), CODERS):
        if (coder == "f2" and (bits != 256 or step != 0.125)) or (order == "learned" and bits == 256):
            continue
        out.append(dict(feature_budget=budget, descriptor_bits=bits, descriptor_bit_order=order,
                        keypoint_step_px=step, feature_coder=coder))
    return out


@pytest.mark.parametrize("n", [0, 1, 500])
@pytest.mark.parametrize("opts", _options(), ids=lambda o: "-".join(str(v) for v in o.values()))
def test_round_trip_is_exact_under_every_option(opts: dict, n: int) -> None:
    cfg = CommonViewConfig(**opts)
    sent = features_to_send(_extracted(n, n + 1), cfg)
    got = decode_features(encode_features(sent))
    assert len(sent) == min(n, opts["feature_budget"] or n)
    assert sent.descriptors.shape == (len(sent), opts["descriptor_bits"] // 8)
    assert got.coder == opts["feature_coder"] and sent.response is None
    assert np.array_equal(got.keypoints_px, sent.keypoints_px) and np.array_equal(got.descriptors, sent.descriptors)
    assert np.array_equal(got.up_body, sent.up_body)
    # keypoints on the option's grid
    assert np.array_equal(sent.keypoints_px / opts["keypoint_step_px"], np.round(sent.keypoints_px / opts["keypoint_step_px"]))


def test_todays_policy_sends_the_features_unchanged() -> None:
    f = _extracted(400, 3)
    g = features_to_send(f, CommonViewConfig())   # the default is today's policy
    assert np.array_equal(g.keypoints_px, f.keypoints_px) and np.array_equal(g.descriptors, f.descriptors)
    assert g.coder == "f2"


def test_budget_keeps_the_strongest_and_bits_the_first_tests() -> None:
    f = _extracted(100, 4)
    keep = strongest(f, 10)
    assert set(keep) == set(np.argsort(-f.response)[:10])
    g = features_to_send(f, CommonViewConfig(feature_budget=10, descriptor_bits=64, feature_coder="zlib"))
    assert {tuple(r) for r in g.descriptors} == {tuple(r) for r in f.descriptors[keep, :8]}
    # the learned order keeps the tests it names, packed in that order
    from uavrel.vision.bitorder import LEARNED
    h = features_to_send(f, CommonViewConfig(descriptor_bits=16, descriptor_bit_order="learned", feature_coder="zlib"))
    tests = np.unpackbits(f.descriptors, axis=1, bitorder="little")[:, list(LEARNED[:16])]
    assert {tuple(r) for r in np.unpackbits(h.descriptors, axis=1, bitorder="little")} == {tuple(r) for r in tests}
    # without responses: an evenly spaced subset
    assert len(strongest(Features(f.keypoints_px, f.descriptors), 10)) == 10


def test_the_policy_is_deterministic_and_what_a_neighbour_decodes() -> None:
    cfg = CommonViewConfig(feature_budget=200, descriptor_bits=96, keypoint_step_px=0.25, feature_coder="lzma")
    a, b = features_to_send(_extracted(800, 5), cfg), features_to_send(_extracted(800, 5), cfg)
    assert encode_features(a) == encode_features(b)
    assert encode_features(decode_features(encode_features(a))) == encode_features(a)


@pytest.mark.parametrize("order", ["pattern", "learned"])
def test_own_set_for_asymmetric_matching_keeps_every_feature_with_the_sent_tests(order: str) -> None:
    f = _extracted(600, 10)
    cfg = CommonViewConfig(feature_budget=200, descriptor_bits=96, descriptor_bit_order=order, keypoint_step_px=0.5,
                           feature_coder="lzma")
    own, sent = features_to_match_own(f, cfg), features_to_send(f, cfg)
    assert len(own) == len(f) and own.response is None
    assert np.array_equal(own.keypoints_px, f.keypoints_px)          # full precision, not the sent grid
    assert own.descriptors.shape == (len(f), 12) == (len(f), sent.descriptors.shape[1])
    # a sent feature's descriptor is its own-set descriptor: the same tests are compared on both sides
    assert {tuple(r) for r in sent.descriptors} <= {tuple(r) for r in own.descriptors}
    assert np.array_equal(features_to_match_own(f, CommonViewConfig()).descriptors, f.descriptors)


def test_compact_options_are_smaller() -> None:
    f = _extracted(1000, 6)
    today = len(encode_features(features_to_send(f, CommonViewConfig(
        descriptor_bits=256, keypoint_step_px=0.125, feature_coder="f2"))))
    small = len(encode_features(features_to_send(f, CommonViewConfig(
        feature_budget=500, descriptor_bits=128, keypoint_step_px=0.25, feature_coder="lzma"))))
    assert small < today / 3.5


def test_f3_encoder_refuses_unsorted_keypoints() -> None:
    f = _extracted(50, 7)
    with pytest.raises(ValueError):
        encode_features(Features(f.keypoints_px[::-1].copy(), f.descriptors, coder="zlib"))
    with pytest.raises(ValueError):
        encode_features(Features(f.keypoints_px, f.descriptors, coder="brotli"))


@pytest.mark.parametrize("coder", ["zlib", "lzma"])
def test_f3_compression_bomb_is_refused_after_its_cap(coder: str) -> None:
    import zlib
    big = b"\0" * 20_000_000
    kp = zlib.compress(big, 9) if coder == "zlib" else lzma.compress(
        big, lzma.FORMAT_RAW, filters=[{"id": lzma.FILTER_LZMA2, "preset": 9}])
    code = {"zlib": 1, "lzma": 2}[coder]
    blob = struct.pack("<2sBBIBBI", b"F3", 0, code, 10, 16, 3, len(kp)) + kp + b"x" * 160
    with pytest.raises(ValueError, match="cap"):
        decode_features(blob)


@settings(max_examples=150, deadline=None)
@given(st.integers(min_value=0, max_value=10_000), st.integers(min_value=0, max_value=255),
       st.sampled_from(["zlib", "lzma"]))
def test_corrupted_f3_blob_never_crashes(pos: int, val: int, coder: str) -> None:
    cfg = CommonViewConfig(feature_budget=40, descriptor_bits=128, keypoint_step_px=0.25, feature_coder=coder)
    blob = bytearray(encode_features(features_to_send(_extracted(60, 8), cfg)))
    blob[pos % len(blob)] = val
    try:
        g = decode_features(bytes(blob))
    except ValueError:
        return
    assert g.keypoints_px.shape == (len(g), 2) and 1 <= g.descriptors.shape[1] <= 32


@pytest.mark.parametrize("coder", ["zlib", "lzma"])
def test_truncated_f3_blob_raises(coder: str) -> None:
    cfg = CommonViewConfig(feature_budget=40, descriptor_bits=128, feature_coder=coder)
    blob = encode_features(features_to_send(_extracted(60, 9), cfg))
    for cut in (0, 3, 15, len(blob) // 3, len(blob) - 1):
        with pytest.raises(ValueError):
            decode_features(blob[:cut])


@pytest.mark.parametrize("override", [
    "sensors.common_view.descriptor_bits=100", "sensors.common_view.keypoint_step_px=0.3",
    "sensors.common_view.feature_coder=brotli", "sensors.common_view.feature_budget=-1",
])
def test_bad_option_is_a_one_line_scenario_error(override: str) -> None:
    with pytest.raises(ScenarioError) as exc:
        load_scenario(PAPER_20, [override])
    assert "\n" not in str(exc.value) and "common_view" in str(exc.value)


def test_f2_with_a_compact_option_is_a_one_line_scenario_error() -> None:
    with pytest.raises(ScenarioError) as exc:
        load_scenario(PAPER_20, ["sensors.common_view.feature_coder=f2",
                                                  "sensors.common_view.descriptor_bits=128"])
    assert "\n" not in str(exc.value) and "f2" in str(exc.value)
