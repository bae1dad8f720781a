"""The radio envelope: one msgpack map per message, validated on decode.

Envelope keys: ``v`` (version), ``type`` ("init" | "state" | "cup" | "cdown" | "fix" | "dgs" | "asapp"),
``src``, ``seq``,
``phase``,
``slot``, ``tv_ns`` (virtual send time), ``tw_ns`` (wall send time), ``body``, and ``tag``
(HMAC-SHA256 over the rest, when the run has a key). Both executors pass every radio
message through :func:`encode` and :func:`decode`, so the receiver's copy of a state is
bit-identical in the in-process executor and in the swarm, and byte counts are real.
Anything malformed raises :class:`CodecError` (a :class:`Malformed`, the one exception type
every decoder of the wire raises, also ``uavrel.net.ctrl``); callers count and drop it. Decoding
checks every field's type, range and finiteness, refuses envelopes over
:data:`MAX_ENVELOPE_BYTES` and caps the decompressed feature blob (``uavrel.vision.codec``).
"""

from __future__ import annotations

import hashlib
import hmac
import math
from dataclasses import dataclass, field

import msgpack
import numpy as np

from uavrel.graph.measurements import Detection, Range
from uavrel.lie import Pose, R_from_quat, quat_from_R
from uavrel.schemes.coarse import System, unpack_step
from uavrel.schemes.messages import (
    DGS_POSE_VALUES,
    DGS_VALUES,
    TRUST_LEVELS,
    AsappState,
    CoarseDown,
    CoarseUp,
    DgsState,
    FrameFix,
    InitCmd,
    Message,
    StateRefresh,
)
from uavrel.vision.codec import decode_features, encode_features

VERSION = 1
#: Largest envelope accepted (an Init_cmd with the codec's maximum of features is ~2.4 MB).
MAX_ENVELOPE_BYTES = 4 << 20
#: Integers on the wire: ids, counters, slots, times in ns (non-negative, int64).
MAX_INT = (1 << 63) - 1
#: Largest coordinate of a position on the wire (m).
MAX_POSITION_M = 1e7
#: UAV ids (senders, range and detection ends, frame roots).
MAX_ID = (1 << 31) - 1


class Malformed(ValueError):
    """Bytes from the wire that are not a valid uavrel message (radio or control)."""


class CodecError(Malformed):
    """Bytes that are not a valid uavrel radio envelope."""


@dataclass(frozen=True)
class Envelope:
    msg: Message
    seq: int
    phase: int
    slot: int
    tv_ns: int
    tw_ns: int


def _pose_out(p: Pose) -> list[float]:
    return [float(x) for x in p.t] + [float(x) for x in quat_from_R(p.R)]


def _pose_in(v: object) -> Pose:
    if (not isinstance(v, list) or len(v) != 7 or not all(_num(x) for x in v)
            or not all(abs(x) <= MAX_POSITION_M for x in v[:3]) or not all(abs(x) <= 2.0 for x in v[3:])):
        raise CodecError("bad pose")
    q = np.asarray(v[3:], dtype=float)
    if not 0.5 < np.linalg.norm(q) < 1.5:
        raise CodecError("bad quaternion")
    return Pose(R_from_quat(q), np.asarray(v[:3], dtype=float))


def _body(msg: Message) -> dict:
    if isinstance(msg, DgsState):
        return {"g": msg.stage, "w": msg.sweep, "y": [float(x) for x in msg.values]}
    if isinstance(msg, AsappState):
        return {"k": msg.k, "y": [float(x) for x in msg.x], **({"s": [[j, float(v)] for j, v in msg.scales]}
                                                              if msg.scales else {})}
    if isinstance(msg, StateRefresh):
        return {"it": msg.iteration, "x": _pose_out(msg.pose)}
    if isinstance(msg, FrameFix):
        return {"X": [list(f) for f in msg.fixes]}
    if isinstance(msg, CoarseUp):
        b = {"c": msg.cycle, "p": msg.parent, "n": msg.n, "a": _coarse_out(msg.at_x)}
        if msg.at_cand is not None:
            b.update(m=msg.n_cand, b=_coarse_out(msg.at_cand))
        return b
    if isinstance(msg, CoarseDown):
        return {"c": msg.cycle, "A": bool(msg.accept), "S": bool(msg.stop),
                "x": None if msg.xi is None else _coarse_out(msg.xi)}
    return {
        "x": _pose_out(msg.pose), "L": msg.layer,
        "d": [[r.i, r.j, r.d_m, r.sigma_m] for r in msg.ranges],
        "u": [[m.i, m.j, m.u_px[0], m.u_px[1], m.sigma_px] for m in msg.detections],
        "z": encode_features(msg.features) if msg.features is not None else None,
        **({"T": msg.trust} if msg.trust else {}),
        **({"F": list(msg.frame)} if msg.frame is not None else {}),
        **({"X": [list(f) for f in msg.fixes]} if msg.fixes else {}),
        **({"O": _pose_out(msg.root_motion)} if msg.root_motion is not None else {}),
    }


def encode(e: Envelope, key: bytes | None = None) -> bytes:
    """Envelope -> bytes; :func:`decode` gives the envelope back (``key``: sign it with the run key)."""
    msg = e.msg
    env = {"v": VERSION, "type": msg.kind, "src": msg.src, "seq": e.seq, "phase": e.phase, "slot": e.slot,
           "tv_ns": e.tv_ns, "tw_ns": e.tw_ns, "body": _body(msg)}
    if key is not None:
        env["tag"] = hmac.new(key, msgpack.packb(env, use_bin_type=True), hashlib.sha256).digest()
    return msgpack.packb(env, use_bin_type=True)


def _ints(v: object, n: int) -> bool:
    return isinstance(v, list) and len(v) == n


def _num(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _pos(x: object) -> bool:
    """A finite number > 0 (a standard deviation)."""
    return _num(x) and x > 0


def _int(x: object, lo: int = 0, hi: int = MAX_INT) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and lo <= x <= hi


def _id(x: object) -> bool:
    return _int(x, 1, MAX_ID)


def _list(v: object, what: str) -> list:
    """An optional list field (absent or nil: empty)."""
    if v is None:
        return []
    if not isinstance(v, list):
        raise CodecError(f"bad {what}: not a list")
    return v


def _coarse_out(v: tuple[float, ...]) -> list:
    """A coarse vector on the wire: its head (cost or count) as a float, the rest as one
    little-endian float32 blob (the senders rounded them to float32 already, so this is exact)."""
    return [float(v[0]), np.asarray(v[1:], dtype="<f4").tobytes()]


def _coarse_floats(v: object, parse, what: str) -> tuple[float, ...]:
    """A variable-length coarse vector, checked by the parser its receiver will use."""
    if (not isinstance(v, list) or len(v) != 2 or not _num(v[0]) or not isinstance(v[1], bytes)
            or len(v[1]) % 4):
        raise CodecError(f"bad {what}")
    out = (float(v[0]), *(float(x) for x in np.frombuffer(v[1], dtype="<f4")))
    try:
        parse(out)
    except ValueError:
        raise CodecError(f"bad {what}") from None
    return out


def _count(v: object, what: str) -> int:
    if not _int(v):
        raise CodecError(f"bad {what}")
    return v


def _decode_coarse(kind: str, src: int, b: dict) -> Message:
    cycle = _count(b.get("c"), "cycle")
    if kind == "cup":
        at_cand = _coarse_floats(b["b"], System.unpack, "coarse sums") if b.get("b") is not None else None
        return CoarseUp(src, cycle, _count(b.get("p"), "parent"), _count(b.get("n"), "count"),
                        _coarse_floats(b.get("a"), System.unpack, "coarse sums"),
                        _count(b.get("m", 0), "count"), at_cand)
    if not isinstance(b.get("A"), bool) or not isinstance(b.get("S"), bool):
        raise CodecError("bad coarse decision")
    xi = _coarse_floats(b["x"], unpack_step, "coarse step") if b.get("x") is not None else None
    return CoarseDown(src, cycle, b["A"], xi, b["S"])


def _decode_body(kind: str, src: int, b: object) -> Message:
    if not isinstance(b, dict):
        raise CodecError("body is not a map")
    if kind in ("cup", "cdown"):
        return _decode_coarse(kind, src, b)
    if kind in ("dgs", "asapp"):
        return _decode_baseline(kind, src, b)
    if kind == "state":
        it = b.get("it")
        if not _int(it):
            raise CodecError("bad iteration")
        return StateRefresh(src, it, _pose_in(b.get("x")))
    if kind == "fix":
        fixes = _fixes_in(b.get("X"))
        if not fixes:
            raise CodecError("bad frame fix: none")
        return FrameFix(src, fixes)
    if kind != "init":
        raise CodecError(f"unknown type {kind[:20]!r}")
    layer = b.get("L")
    if not _int(layer, 1, MAX_ID):
        raise CodecError("bad layer")
    ranges, dets = [], []
    for r in _list(b.get("d"), "ranges"):
        if not (_ints(r, 4) and _id(r[0]) and _id(r[1]) and _num(r[2]) and _pos(r[3])):
            raise CodecError("bad range")
        ranges.append(Range(r[0], r[1], float(r[2]), float(r[3])))
    for m in _list(b.get("u"), "detections"):
        if not (_ints(m, 5) and _id(m[0]) and _id(m[1]) and _num(m[2]) and _num(m[3]) and _pos(m[4])):
            raise CodecError("bad detection")
        dets.append(Detection(m[0], m[1], (float(m[2]), float(m[3])), float(m[4])))
    z = b.get("z")
    try:
        feats = decode_features(z) if z is not None else None
    except ValueError as exc:
        raise CodecError(str(exc)) from None
    trust = b.get("T", 0)
    if not _int(trust) or trust not in TRUST_LEVELS:
        raise CodecError("bad trust level")
    frame = b.get("F")
    if frame is not None:
        if not (_ints(frame, 4) and _id(frame[0]) and all(_num(x) for x in frame[1:])):
            raise CodecError("bad frame")
        frame = (frame[0], float(frame[1]), float(frame[2]), float(frame[3]))
    motion = _pose_in(b["O"]) if b.get("O") is not None else None
    return InitCmd(src, _pose_in(b.get("x")), layer, tuple(ranges), tuple(dets), feats, trust, frame,
                   _fixes_in(b.get("X")), motion)


def _floats(v: object, n: int, what: str) -> tuple[float, ...]:
    """Exactly ``n`` finite numbers, each at most :data:`MAX_POSITION_M` in size."""
    if not (isinstance(v, list) and len(v) == n and all(_num(x) and abs(x) <= MAX_POSITION_M for x in v)):
        raise CodecError(f"bad {what}")
    return tuple(float(x) for x in v)


def _decode_baseline(kind: str, src: int, b: dict) -> Message:
    """The DGS and ASAPP bodies (BASELINES.md sections 1-2)."""
    if kind == "dgs":
        stage, sweep = _count(b.get("g"), "dgs stage"), _count(b.get("w"), "dgs sweep")
        return DgsState(src, stage, sweep, _floats(b.get("y"), DGS_VALUES.get(stage, DGS_POSE_VALUES), "dgs values"))
    k = _count(b.get("k"), "asapp counter")
    scales = []
    for e in _list(b.get("s"), "asapp scales"):
        if not (_ints(e, 2) and _id(e[0]) and _num(e[1]) and 0 <= e[1] <= MAX_POSITION_M):
            raise CodecError("bad asapp scale")
        scales.append((e[0], float(e[1])))
    return AsappState(src, k, _floats(b.get("y"), 12, "asapp pose"), tuple(scales))


def _fixes_in(v: object) -> tuple[tuple[int, float], ...]:
    """LTI frame rotations: [[frame root, rad], ...] (absent: none)."""
    if v is None:
        return ()
    if not isinstance(v, list):
        raise CodecError("bad frame fix")
    fixes = []
    for f in v:
        if not (_ints(f, 2) and _id(f[0]) and _num(f[1])):
            raise CodecError("bad frame fix")
        fixes.append((f[0], float(f[1])))
    return tuple(fixes)


_HEADER = ("src", "seq", "phase", "slot", "tv_ns", "tw_ns")


def _unpack(data: object, key: bytes | None) -> dict:
    """Envelope bytes -> the checked header map (body not yet looked at)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise CodecError("not bytes")
    if len(data) > MAX_ENVELOPE_BYTES:
        raise CodecError(f"envelope too large ({len(data)} bytes > {MAX_ENVELOPE_BYTES})")
    try:
        env = msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several exception types on garbage
        raise CodecError(f"not msgpack: {type(exc).__name__}") from None
    if not isinstance(env, dict) or env.get("v") != VERSION or isinstance(env.get("v"), bool):
        raise CodecError("not a uavrel envelope")
    if key is not None:
        tag = env.pop("tag", None)
        try:
            want = hmac.new(key, msgpack.packb(env, use_bin_type=True), hashlib.sha256).digest()
        except Exception as exc:   # a map msgpack cannot re-pack (e.g. a float key): not ours
            raise CodecError(f"not a uavrel envelope: {type(exc).__name__}") from None
        if not isinstance(tag, bytes) or not hmac.compare_digest(tag, want):
            raise CodecError("bad authentication tag")
    for k in _HEADER:
        if not _int(env.get(k)):
            raise CodecError(f"bad {k}")
    if not _id(env["src"]):
        raise CodecError("bad src")
    if not isinstance(env.get("type"), str):
        raise CodecError("bad type")
    return env


def peek(data: bytes, key: bytes | None = None) -> tuple[int, int, int]:
    """Envelope bytes -> (src, seq, phase), the header checked as :func:`decode` does and the body
    not decoded (the scheduler's MAC needs no more); raises :class:`CodecError`."""
    env = _unpack(data, key)
    return env["src"], env["seq"], env["phase"]


@dataclass(frozen=True)
class Header:
    """An envelope's checked header, its body not yet decoded (:func:`decode_header`).

    A receiver needs no more to file a radio message, judge its slot and ask its link model
    whether it was heard; only a message it hears needs its body (:func:`decode_message`). In a
    swarm every UAV process receives every radio message, most of them from UAVs out of its
    radio range, so decoding those bodies (poses, feature sets) would be work done many times
    over that changes nothing."""

    src: int
    kind: str
    seq: int
    phase: int
    slot: int
    tv_ns: int
    tw_ns: int
    body: object = field(default=None, repr=False, compare=False)


def decode_header(data: bytes, key: bytes | None = None) -> Header:
    """Envelope bytes -> :class:`Header` (the header checked as :func:`decode` checks it); raises
    :class:`CodecError`."""
    env = _unpack(data, key)
    return Header(env["src"], env["type"], env["seq"], env["phase"], env["slot"], env["tv_ns"], env["tw_ns"],
                  env.get("body"))


def decode_message(h: Header) -> Message:
    """The message of a :class:`Header` from :func:`decode_header`; raises :class:`CodecError` on a
    malformed body (the checks of :func:`decode`)."""
    return _decode_body(h.kind, h.src, h.body)


def decode(data: bytes, key: bytes | None = None) -> Envelope:
    """Envelope bytes -> :class:`Envelope`; raises :class:`CodecError` on anything malformed."""
    h = decode_header(data, key)
    return Envelope(decode_message(h), h.seq, h.phase, h.slot, h.tv_ns, h.tw_ns)
