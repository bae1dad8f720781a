from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavrel.graph.measurements import Detection, Range
from uavrel.lie import Pose, R_from_ypr
from uavrel.net.codec import CodecError, Envelope, decode, encode
from uavrel.schemes.messages import InitCmd, StateRefresh
from uavrel.sensors.frontend import Features, quantise_keypoints


def _init() -> InitCmd:
    rng = np.random.default_rng(0)
    f = Features(quantise_keypoints(rng.uniform(0, 900, (50, 2))), rng.integers(0, 256, (50, 32), dtype=np.uint8))
    return InitCmd(3, Pose(R_from_ypr(0.1, 0.2, 0.3), np.array([1.0, 2.0, 3.0])), 2,
                   (Range(1, 3, 55.5, 0.1),), (Detection(3, 4, (100.5, 200.25), 2.0),), f)


def test_round_trip_both_types_and_auth() -> None:
    m = _init()
    env = decode(encode(Envelope(m, 7, 3, 1, 10, 20)))
    assert env.seq == 7 and env.phase == 3 and env.msg.layer == 2 and env.msg.ranges == m.ranges
    assert np.array_equal(env.msg.features.keypoints_px, m.features.keypoints_px)
    s = StateRefresh(4, 9, m.pose)
    got = decode(encode(Envelope(s, 1, 2, 0, 0, 0))).msg
    assert got.iteration == 9 and np.allclose(got.pose.R, s.pose.R, atol=1e-12)
    key = b"k" * 32
    data = encode(Envelope(s, 1, 2, 0, 0, 0), key=key)
    assert decode(data, key=key).msg.src == 4
    with pytest.raises(CodecError, match="authentication"):
        decode(data, key=b"x" * 32)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_garbage_never_raises_anything_but_codec_error(data: bytes) -> None:
    try:
        decode(data)
    except CodecError:
        pass


def test_truncated_and_mutated_messages_are_rejected() -> None:
    data = encode(Envelope(_init(), 1, 1, 0, 0, 0))
    for cut in (1, 10, len(data) // 2, len(data) - 1):
        with pytest.raises(CodecError):
            decode(data[:cut])
    import msgpack
    env = msgpack.unpackb(data, raw=False)
    env["body"]["x"] = [float("nan")] * 7
    with pytest.raises(CodecError):
        decode(msgpack.packb(env, use_bin_type=True))


def test_feature_blob_carries_the_gravity_vector_exactly() -> None:
    from uavrel.vision.codec import decode_features, encode_features
    rng = np.random.default_rng(1)
    up = np.array([0.01, -0.02, 0.9997], np.float32)
    f = Features(quantise_keypoints(rng.uniform(0, 900, (20, 2))), rng.integers(0, 256, (20, 32), dtype=np.uint8), up)
    g = decode_features(encode_features(f))
    assert np.array_equal(g.up_body, up) and np.array_equal(g.keypoints_px, f.keypoints_px)
    assert decode_features(encode_features(Features(f.keypoints_px, f.descriptors))).up_body is None


def test_coarse_messages_round_trip_and_malformed_sums_are_rejected() -> None:
    from uavrel.schemes.coarse import System, pack_step
    from uavrel.schemes.messages import CoarseDown, CoarseUp

    rng = np.random.default_rng(2)
    s = System(12.5, True)
    s.g[(0, 0)] = rng.normal(size=6)
    s.g[(1, -2)] = rng.normal(size=6)
    s.H[((0, 0), (0, 0))] = np.eye(6)
    s.H[((0, 0), (1, -2))] = rng.normal(size=(6, 6))
    up = CoarseUp(5, 3, 2, 4, s.pack(), 4, System(11.0).pack())
    got = decode(encode(Envelope(up, 1, 2, 0, 0, 0))).msg
    assert got == up
    down = CoarseDown(1, 3, True, pack_step({(0, 0): rng.normal(size=6)}), False)
    assert decode(encode(Envelope(down, 1, 2, 0, 0, 0))).msg == down
    broken = CoarseUp(5, 3, 2, 4, s.pack()[:-3], 0, None)          # truncated block
    with pytest.raises(CodecError, match="coarse sums"):
        decode(encode(Envelope(broken, 1, 2, 0, 0, 0)))
    with pytest.raises(CodecError, match="coarse step"):
        decode(encode(Envelope(CoarseDown(1, 3, False, (2.0, 0.0, 0.0, 1.0), False), 1, 2, 0, 0, 0)))


def test_frame_and_fixes_round_trip_and_malformed_ones_are_rejected() -> None:
    import dataclasses

    import msgpack

    from uavrel.schemes.messages import TRUST_FRAME
    m = dataclasses.replace(_init(), trust=TRUST_FRAME, frame=(7, 1.5, -2.0, 110.0), fixes=((7, 0.25), (12, -1.0)))
    got = decode(encode(Envelope(m, 1, 2, 0, 0, 0))).msg
    assert got.trust == TRUST_FRAME and got.frame == m.frame and got.fixes == m.fixes
    assert decode(encode(Envelope(_init(), 1, 2, 0, 0, 0))).msg.frame is None       # absent: an ordinary Init_cmd
    from uavrel.schemes.messages import FrameFix
    fx = decode(encode(Envelope(FrameFix(5, ((7, 0.25),)), 1, 2, 0, 0, 0))).msg
    assert isinstance(fx, FrameFix) and fx.src == 5 and fx.fixes == ((7, 0.25),)
    with pytest.raises(CodecError, match="frame fix"):
        decode(encode(Envelope(FrameFix(5, ()), 1, 2, 0, 0, 0)))
    env = msgpack.unpackb(encode(Envelope(m, 1, 2, 0, 0, 0)), raw=False)
    for key, bad in (("F", [7, 1.0]), ("F", ["7", 1.0, 2.0, 3.0]), ("X", [[7, float("nan")]]), ("X", [[7]])):
        body = dict(env["body"], **{key: bad})
        with pytest.raises(CodecError, match="frame"):
            decode(msgpack.packb({**env, "body": body}, use_bin_type=True))


def test_uav1s_relayed_displacement_round_trips_and_a_malformed_one_is_rejected() -> None:
    import dataclasses

    import msgpack

    motion = Pose(R_from_ypr(0.03, 0.0, -0.01), np.array([5.0, 0.2, -0.1]))
    m = dataclasses.replace(_init(), root_motion=motion)
    got = decode(encode(Envelope(m, 1, 2, 0, 0, 0))).msg
    assert np.allclose(got.root_motion.t, motion.t) and np.allclose(got.root_motion.R, motion.R, atol=1e-12)
    assert decode(encode(Envelope(_init(), 1, 2, 0, 0, 0))).msg.root_motion is None    # absent: none
    env = msgpack.unpackb(encode(Envelope(m, 1, 2, 0, 0, 0)), raw=False)
    with pytest.raises(CodecError, match="pose"):
        decode(msgpack.packb({**env, "body": dict(env["body"], O=[1.0, 2.0])}, use_bin_type=True))
