"""Structure-aware fuzzing of every decoder of the wire (issue 15, item 5).

For each message family (radio envelopes init / state / cup / cdown / fix / dgs / asapp and their header as the
scheduler's MAC reads it; the scheduler's commands phase / grant / close / drop / stop; the agents'
begun / report; the register queryable's requests and replies) a valid message is built with the
project's own encoders, then mutated: a field replaced by a value of the wrong type, NaN, ±inf, a
huge or negative integer, nested garbage; a key removed or added; the packed bytes truncated,
flipped or replaced by random bytes. The decode / validate functions must either return a valid
object (it re-encodes and decodes to the same thing) or raise :class:`uavrel.net.codec.Malformed`,
never anything else.

CI runs :data:`PER_FAMILY` structured messages per family, derandomized (the same examples on
every run). ``pytest -m slow tests/test_fuzz_wire.py`` runs :data:`SLOW_PER_FAMILY` per family
with random seeds (``FUZZ_PER_FAMILY=N`` changes that figure). For a run of an hour or more,
repeat that command with a moderate ``FUZZ_PER_FAMILY`` (say 100,000)
rather than one huge figure: within one hypothesis run the cost per example and the memory grow
(4 M in one run used 75 CPU-minutes and 6 GB without finishing its first family).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from collections import Counter

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uavrel.net import ctrl
from uavrel.graph.measurements import Detection, Range
from uavrel.lie import Pose, R_from_ypr
from uavrel.net.codec import Envelope, Malformed, decode, encode, peek
from uavrel.schemes.coarse import System, pack_step
from uavrel.schemes.messages import (
    TRUST_FRAME, AsappState, CoarseDown, CoarseUp, DgsState, FrameFix, InitCmd, StateRefresh, check_message,
)
from uavrel.schemes.schedule import Phase, PhaseReport
from uavrel.sensors.frontend import Features, quantise_keypoints

PER_FAMILY = 10_000
SLOW_PER_FAMILY = int(os.environ.get("FUZZ_PER_FAMILY", "200000"))
NATIVE_PER_FAMILY = 200
BATCH = 50                      # structured messages per hypothesis example (one seed)
COUNTS: Counter[str] = Counter()


# ---------------------------------------------------------------------- valid messages
def _pose(k: int) -> Pose:
    return Pose(R_from_ypr(0.1 * k, 0.2, -0.3), np.array([1.0 + k, -2.0, 30.0]))


def _features(n: int, seed: int, up: bool) -> Features:
    rng = np.random.default_rng(seed)
    kp = quantise_keypoints(rng.uniform(0, 900, (n, 2)))
    if seed % 2:          # sorted by (v, u), as the extractor emits them: the varint path
        kp = kp[np.lexsort((kp[:, 0], kp[:, 1]))]
    return Features(kp, rng.integers(0, 256, (n, 32), dtype=np.uint8),
                    np.array([0.01, -0.02, 0.9997], np.float32) if up else None)


def _compact_features(n: int, seed: int, width: int, step: float, coder: str) -> Features:
    """Format F3 features (a sending policy's output): a coarser grid, sorted, fewer descriptor bytes."""
    rng = np.random.default_rng(seed)
    kp = (np.round(rng.uniform(0, 900, (n, 2)) / step) * step).astype(np.float32)
    kp = kp[np.lexsort((kp[:, 0], kp[:, 1]))]
    return Features(kp, rng.integers(0, 256, (n, width), dtype=np.uint8), None, coder=coder)


def _system() -> System:
    rng = np.random.default_rng(2)
    s = System(12.5, True)
    s.g[(0, 0)] = rng.normal(size=6)
    s.H[((0, 0), (0, 0))] = np.eye(6)
    return s


RADIO = {
    "init": [
        InitCmd(3, _pose(0), 2, (Range(1, 3, 55.5, 0.1),), (Detection(3, 4, (100.5, 200.25), 2.0),),
                _features(12, 1, True)),
        InitCmd(7, _pose(1), 1, (), (), _features(5, 2, False), TRUST_FRAME, (7, 1.5, -2.0, 110.0), ((7, 0.25),)),
        InitCmd(2, _pose(2), 4, (Range(2, 5, 10.0, 0.2), Range(2, 6, 11.0, 0.2)), (), None, 1),
        InitCmd(6, _pose(3), 2, (Range(6, 2, 20.0, 0.1),), (), _compact_features(9, 3, 16, 0.25, "lzma")),
        InitCmd(8, _pose(4), 3, (), (), _compact_features(7, 4, 8, 1.0, "zlib")),
    ],
    "state": [StateRefresh(4, 9, _pose(3)), StateRefresh(1, 0, _pose(4))],
    "cup": [CoarseUp(5, 3, 2, 4, _system().pack(), 4, System(11.0).pack()), CoarseUp(2, 0, 1, 1, System(3.0).pack())],
    "cdown": [CoarseDown(1, 3, True, pack_step({(0, 0): np.arange(6.0) / 10}), False),
              CoarseDown(1, 4, False, None, True)],
    "fix": [FrameFix(5, ((7, 0.25),)), FrameFix(9, ((7, 0.25), (12, -1.0)))],
    "dgs": [DgsState(4, 0, 3, tuple(np.eye(3).reshape(9) * 0.9)), DgsState(6, 2, 11, (0.01, -0.02, 0.0, 55.0, -3.5, 2.0))],
    "asapp": [AsappState(5, 40, tuple([*np.eye(3).reshape(9), 12.0, -4.0, 0.5]), ((2, 61.5), (9, 0.0))),
              AsappState(2, 0, tuple([*np.eye(3).reshape(9), 0.0, 0.0, 0.0]))],
}
RADIO_BYTES = {k: [encode(Envelope(m, 1 + i, 2 + i, i, 10_000 * i, 20_000 * i)) for i, m in enumerate(v)] for k, v in RADIO.items()}

_REPORT = PhaseReport(3, 5, 0.01, 0.002, 180, True, False, 2, False, 4, 12.5, 0.03, False, True)
CTRL = {
    "phase": [ctrl.pack("phase", **ctrl.phase_fields(Phase(5, "iterate", (1, 2, 3), {1: 0, 2: 1, 3: 0}), 123.5)),
              ctrl.pack("phase", **ctrl.phase_fields(Phase(1, "lti", (1,), {1: 0}), 0.0)),
              ctrl.pack("phase", **ctrl.phase_fields(Phase(9, "stage", (2, 3)), 40.0))],
    "grant": [ctrl.pack("grant", i=5, slot=1)],
    "close": [ctrl.pack("close", i=5, sent={1: 3, 2: 7}, coll=[[3, 2]]), ctrl.pack("close", i=2, sent={}, coll=[])],
    "drop": [ctrl.pack("drop", uav=5, cause="died")],
    "stop": [ctrl.pack("stop", reason="done")],
}
UAV = {
    "begun": [ctrl.pack("begun", uav=3, i=5, send=True, bytes=180, seq=4),
              ctrl.pack("begun", uav=3, i=5, send=False, bytes=0, seq=None)],
    "report": [ctrl.pack("report", uav=3, i=5, **ctrl.report_fields(_REPORT)),
               ctrl.pack("report", uav=3, i=5, **ctrl.report_fields(dataclasses.replace(_REPORT, layer=None,
                                                                                        cost=None)))],
}
QUERY = {
    "register": [ctrl.pack("register", uav=3, pid=4242, host="host-a"),
                 ctrl.pack("register", uav=3, pid=4242, host="host-a", nonce=b"n" * 16, proof=b"p" * 32)],
    "ready": [ctrl.pack("ready", uav=10, pid=1, host="h")],
}
REPLY = {
    "register": [ctrl.pack("register", ok=True, scenario="name: x\n", n=10),
                 ctrl.pack("register", ok=False, error="UAV 3 is already registered")],
    "ready": [ctrl.pack("ready", ok=True)],
}


# ---------------------------------------------------------------------- checks (the oracle)
def _same_floats(a, b) -> bool:
    return np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=0, atol=1e-9)


def check_radio(data: bytes) -> None:
    try:
        env = decode(data)
    except Malformed:
        return
    check_message(env.msg)
    again = decode(encode(env))
    assert type(again.msg) is type(env.msg) and again.msg.src == env.msg.src and again.seq == env.seq
    assert peek(data) == (env.msg.src, env.seq, env.phase)


def check_header(data: bytes) -> None:
    try:
        src, seq, phase = peek(data)
    except Malformed:
        return
    assert all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in (src, seq, phase))


def check_cmd(data: bytes) -> None:
    try:
        op, val = ctrl.sched_cmd_from(ctrl.unpack(data))
    except Malformed:
        return
    if op == "phase":
        p, vms = val
        assert math.isfinite(vms) and p.index >= 1 and all(isinstance(a, int) for a in p.active)
        assert ctrl.phase_from(ctrl.unpack(ctrl.pack("phase", **ctrl.phase_fields(p, vms)))) == (p, vms)
        assert p.n_slots >= 0
    elif op == "grant":
        assert all(isinstance(x, int) and x >= 0 for x in val)
    elif op == "close":
        i, sent, coll = val
        assert isinstance(i, int) and all(isinstance(k, int) and isinstance(v, int) for k, v in sent.items())
        assert all(isinstance(a, int) and isinstance(b, int) for a, b in coll)
    elif op == "drop":
        assert isinstance(val[0], int) and (val[1] is None or isinstance(val[1], str))
    else:
        assert val is None or isinstance(val, str)


def check_uav(data: bytes, what: str) -> None:
    try:
        uav, i, body = ctrl.uav_msg_from(ctrl.unpack(data), what)
    except Malformed:
        return
    assert isinstance(uav, int) and isinstance(i, int)
    if what == "report":
        assert isinstance(body, PhaseReport)
        assert math.isfinite(body.begin_s + body.end_s + body.cpu_s) and isinstance(body.stopped, bool)
        assert ctrl.report_from(ctrl.unpack(ctrl.pack("report", **ctrl.report_fields(body)))) == body
    else:
        assert isinstance(body, ctrl.Begun) and isinstance(body.send, bool) and isinstance(body.bytes, int)


def check_query(data: bytes) -> None:
    try:
        q = ctrl.query_from(ctrl.unpack(data))
    except Malformed:
        return
    assert q.op in ctrl.QUERY_OPS and isinstance(q.uav, int)
    assert q.pid is None or isinstance(q.pid, int)
    assert q.host is None or isinstance(q.host, str)


def check_reply(data: bytes, op: str) -> None:
    try:
        r = ctrl.reply_from(ctrl.unpack(data), op)
    except Malformed:
        return
    assert isinstance(r["ok"], bool)
    assert isinstance(r.get("error", ""), str) and isinstance(r.get("scenario", ""), str)


# ---------------------------------------------------------------------- mutations
_HUGE = [2**63, 2**64 - 1, -(2**63), 2**63 - 1, 2**31, -1, 0, 1, 10**18]
_SPECIAL = [float("nan"), float("inf"), float("-inf"), 1e308, -0.0, 1e-320, 0.5, True, False, None, "", "x" * 40,
            b"", b"\x00" * 7, [], {}, [[]], {"": None}]
_OPS = ["replace", "replace", "replace", "delete", "extra", "wrap", "dup"]
_CUTS = ["none", "none", "none", "none", "truncate", "flip", "random", "append"]


class _Draws:
    """The mutator's choices from a hypothesis ``draw`` (shrinkable: the native test)."""

    def __init__(self, draw) -> None:
        self.draw = draw

    def int(self, lo: int, hi: int) -> int:
        return self.draw(st.integers(lo, hi))

    def pick(self, seq):
        return self.draw(st.sampled_from(seq))

    def garbage(self):
        return self.draw(_garbage)

    def blob(self, lo: int, hi: int) -> bytes:
        return self.draw(st.binary(min_size=lo, max_size=hi))


class _Seeded(_Draws):
    """The same choices from a seeded generator (the bulk: thousands of messages a second)."""

    def __init__(self, seed: int) -> None:
        self.r = np.random.default_rng(seed)

    def int(self, lo: int, hi: int) -> int:
        return int(self.r.integers(lo, hi, endpoint=True))

    def pick(self, seq):
        return seq[int(self.r.integers(len(seq)))]

    def garbage(self, depth: int = 0):
        k = int(self.r.integers(9 if depth < 2 else 6))
        if k == 0:
            return self.pick(_HUGE)
        if k == 1:
            return self.pick(_SPECIAL)
        if k == 2:
            return int(self.r.integers(-(2**63), 2**63 - 1, dtype=np.int64))
        if k == 3:
            return float(self.r.choice([self.r.normal() * 10.0 ** self.r.integers(-300, 300), np.nan, np.inf]))
        if k == 4:
            return "".join(chr(int(c)) for c in self.r.integers(0, 0x2FF, self.r.integers(0, 8)))
        if k == 5:
            return self.blob(0, 24)
        if k == 6:
            return [self.garbage(depth + 1) for _ in range(self.r.integers(0, 4))]
        if k == 7:
            return {self.pick(["i", "op", "x", 0, 7, -1]): self.garbage(depth + 1) for _ in range(self.r.integers(0, 3))}
        return self.nest(int(self.r.integers(1, 200)))

    def nest(self, depth: int):
        v = self.pick(_SPECIAL)
        for _ in range(depth):
            v = [v]
        return v

    def blob(self, lo: int, hi: int) -> bytes:
        return self.r.bytes(int(self.r.integers(lo, hi, endpoint=True)))


_leaf = st.one_of(
    st.sampled_from(_HUGE + _SPECIAL),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8), st.binary(max_size=24), st.booleans(), st.none(),
)
_garbage = st.recursive(_leaf, lambda c: st.one_of(st.lists(c, max_size=4),
                                                   st.dictionaries(st.one_of(st.text(max_size=3), st.integers()),
                                                                   c, max_size=3)), max_leaves=10)


def _paths(obj, path=()):
    """Every (container path, key) in a decoded msgpack structure, down to depth 16 (deeper nesting
    is garbage already; the decoders still get all of it)."""
    out = []
    if len(path) >= 16:
        return out
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.append((path, k))
            out += _paths(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.append((path, i))
            out += _paths(v, path + (i,))
    return out


def _get(obj, path):
    for k in path:
        obj = obj[k]
    return obj


def mutate(c: _Draws, bases: list[bytes]) -> bytes:
    """One structured message: a valid base with 0-3 field mutations (wrong type, NaN / inf, huge
    int, missing / extra key, nested garbage), then maybe a byte-level one (truncation, a flipped
    byte, random bytes, trailing bytes)."""
    data = c.pick(bases)
    obj = msgpack.unpackb(data, raw=False, strict_map_key=False)
    for _ in range(c.int(0, 3)):
        paths = _paths(obj)
        if not paths:
            break
        parent_path, k = paths[c.int(0, len(paths) - 1)]
        parent = _get(obj, parent_path)
        op = c.pick(_OPS)
        if op == "replace":
            parent[k] = c.garbage()
        elif op == "delete":
            del parent[k]
        elif op == "extra":
            if isinstance(parent, dict):
                parent[c.pick(["zz", "tag", "v", 0, 99, -5])] = c.garbage()
            else:
                parent.insert(k, c.garbage())
        elif op == "wrap":          # nested garbage: the value one level deeper
            parent[k] = [parent[k]] if c.int(0, 1) else {"x": parent[k]}
        elif isinstance(parent, list):
            parent.append(parent[k])
    # a mutation msgpack cannot pack (e.g. an int too large) leaves ``data`` the unmutated base
    with contextlib.suppress(ValueError, OverflowError, TypeError):
        data = msgpack.packb(obj, use_bin_type=True)
    cut = c.pick(_CUTS)
    if cut == "truncate" and data:
        data = data[:c.int(0, len(data) - 1)]
    elif cut == "flip" and data:
        i = c.int(0, len(data) - 1)
        data = data[:i] + bytes([data[i] ^ c.int(1, 255)]) + data[i + 1:]
    elif cut == "random":
        data = c.blob(0, 64)
    elif cut == "append":
        data += c.blob(1, 16)
    return data


@st.composite
def mutated(draw, bases: list[bytes]) -> bytes:
    return mutate(_Draws(draw), bases)


# ---------------------------------------------------------------------- families
def _families():
    fam = {}
    for k, b in RADIO_BYTES.items():
        fam[f"radio-{k}"] = (b, check_radio)
    fam["radio-header"] = ([x for b in RADIO_BYTES.values() for x in b], check_header)
    for k, b in CTRL.items():
        fam[f"cmd-{k}"] = (b, check_cmd)
    for k, b in UAV.items():
        fam[f"uav-{k}"] = (b, lambda d, w=k: check_uav(d, w))
    fam["query"] = ([x for b in QUERY.values() for x in b], check_query)
    for k, b in REPLY.items():
        fam[f"reply-{k}"] = (b, lambda d, w=k: check_reply(d, w))
    return fam


FAMILIES = _families()


def _run(name: str, n_messages: int, derandomize: bool) -> None:
    """``n_messages`` structured messages of family ``name``: hypothesis draws the seeds (derandomized
    in CI), each seed a batch of :data:`BATCH` messages from the seeded mutator."""
    bases, check = FAMILIES[name]
    for b in bases:          # the unmutated messages are valid
        check(b)
    COUNTS[name] = 0

    @settings(max_examples=-(-n_messages // BATCH), derandomize=derandomize, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.integers(0, 2**63 - 1))
    def fuzz(seed: int) -> None:
        c = _Seeded(seed)
        for _ in range(BATCH):
            check(mutate(c, bases))          # anything but Malformed propagates and fails the test
            COUNTS[name] += 1

    fuzz()
    assert COUNTS[name] >= n_messages, COUNTS[name]


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_fuzz_family(name: str) -> None:
    _run(name, PER_FAMILY, derandomize=True)


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_fuzz_family_hypothesis_native(name: str) -> None:
    """Every choice drawn by hypothesis itself (so a failure shrinks to a minimal message)."""
    bases, check = FAMILIES[name]

    @settings(max_examples=NATIVE_PER_FAMILY, derandomize=True, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(mutated(bases))
    def fuzz(data: bytes) -> None:
        check(data)

    fuzz()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_fuzz_family_long(name: str) -> None:
    _run(name, SLOW_PER_FAMILY, derandomize=False)


def test_valid_bases_decode() -> None:
    """The oracle's bases really are valid (a fuzz test over rejected bases would prove nothing)."""
    for k, bs in RADIO_BYTES.items():
        for b, m in zip(bs, RADIO[k]):
            assert decode(b).msg.kind == k == m.kind
    for k, bs in CTRL.items():
        for b in bs:
            assert ctrl.sched_cmd_from(ctrl.unpack(b))[0] == k
    for k, bs in UAV.items():
        for b in bs:
            assert ctrl.uav_msg_from(ctrl.unpack(b), k)[0] == 3
    for bs in QUERY.values():
        for b in bs:
            ctrl.query_from(ctrl.unpack(b))
    for k, bs in REPLY.items():
        for b in bs:
            ctrl.reply_from(ctrl.unpack(b), k)
