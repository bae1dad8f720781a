"""Control-plane messages (DESIGN.md "Radio plane and control plane"): msgpack maps.

Scheduler -> all, on one key (``ctrl/sched/cmd``) so that one publisher keeps them in
order: ``phase`` (index, kind, active, slots, virtual start), ``close`` (who really
transmitted, and which radio messages were collisions), ``drop`` (a node left the
schedule), ``stop``. Scheduler -> one UAV, on its own key (``ctrl/sched/grant/<id>``):
``grant`` (its TDMA slot is open). A grant cannot overtake the phase it belongs to: it is
sent only once the UAV answered that phase's announcement.
UAV -> scheduler: ``begun`` (computed; will it transmit, how many bytes) and ``report``
(its :class:`PhaseReport`). Registration and readiness are queries, so the sender knows
they arrived.

Every message is read through one of the ``*_from`` functions below, which check each
field's type, range and finiteness and return plain values; anything else raises
:class:`CtrlError` (a :class:`uavrel.net.codec.Malformed`), never another exception type.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import msgpack

from uavrel.net.codec import MAX_ID, MAX_INT, Malformed
from uavrel.schemes.schedule import Phase, PhaseKind, PhaseReport


class CtrlError(Malformed):
    """Bytes that are not a valid control message."""


#: Largest control message accepted (a phase of 1000 UAVs is ~20 kB, a register reply carries
#: the resolved scenario).
MAX_CTRL_BYTES = 1 << 20
#: Longest list or map in a control message (active nodes, slots, senders, collisions).
MAX_ITEMS = 1 << 16
#: Longest free-text field (host name, drop cause, stop reason, error).
MAX_TEXT = 1024
#: The scheduler's commands, the agents' messages and the register queryable's requests.
SCHED_OPS = ("phase", "grant", "close", "drop", "stop")
UAV_OPS = ("begun", "report")
QUERY_OPS = ("register", "ready")
#: Every kind the planner has (a StrEnum member equals its string on the wire).
PHASE_KINDS = frozenset(PhaseKind)


def pack(op: str, **fields: Any) -> bytes:
    return msgpack.packb({"op": op, **fields}, use_bin_type=True)


def unpack(data: bytes) -> dict:
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise CtrlError("not bytes")
    if len(data) > MAX_CTRL_BYTES:
        raise CtrlError(f"control message too large ({len(data)} bytes)")
    try:
        m = msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several types on garbage
        raise CtrlError(f"not msgpack: {type(exc).__name__}") from None
    if not isinstance(m, dict) or not isinstance(m.get("op"), str):
        raise CtrlError("not a control message")
    return m


# ------------------------------------------------------------------ field checks
def _int(m: dict, k: str, lo: int = 0, hi: int = MAX_INT) -> int:
    v = m.get(k)
    if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
        raise CtrlError(f"bad {k}")
    return v


def _is_int(v: object, lo: int = 0, hi: int = MAX_INT) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


def _is_id(v: object) -> bool:
    return _is_int(v, 1, MAX_ID)


def _float(v: object, what: str, lo: float = 0.0) -> float:
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < lo:
        raise CtrlError(f"bad {what}")
    return float(v)


def _text(v: object, what: str, optional: bool = True) -> str | None:
    if v is None and optional:
        return None
    if not isinstance(v, str) or len(v) > MAX_TEXT:
        raise CtrlError(f"bad {what}")
    return v


def _items(v: object, kind: type, what: str):
    if not isinstance(v, kind) or len(v) > MAX_ITEMS:
        raise CtrlError(f"bad {what}")
    return v


def _op(m: dict, ops: tuple[str, ...]) -> str:
    op = m.get("op")
    if op not in ops:
        raise CtrlError(f"unknown op {str(op)[:20]!r}")
    return op


# ------------------------------------------------------------------ scheduler -> all
def phase_fields(p: Phase, virtual_ms: float) -> dict:
    return {"i": p.index, "kind": p.kind, "active": list(p.active),
            "slots": {int(k): int(v) for k, v in p.slots.items()}, "vms": float(virtual_ms)}


def phase_from(m: dict) -> tuple[Phase, float]:
    i = _int(m, "i", 1)
    kind = m.get("kind")
    if not isinstance(kind, str) or kind not in PHASE_KINDS:
        raise CtrlError("bad phase kind")
    active = _items(m.get("active"), list, "active")
    if not all(_is_id(a) for a in active) or len(set(active)) != len(active):
        raise CtrlError("bad active")
    slots = _items(m.get("slots"), dict, "slots")
    if not all(_is_id(k) and _is_int(v, 0, MAX_ITEMS) for k, v in slots.items()):
        raise CtrlError("bad slots")
    return Phase(i, kind, tuple(active), dict(slots)), _float(m.get("vms"), "vms")


def grant_from(m: dict) -> tuple[int, int]:
    """(phase index, slot)."""
    return _int(m, "i", 1), _int(m, "slot", 0, MAX_ITEMS)


def close_from(m: dict) -> tuple[int, dict[int, int], set[tuple[int, int]]]:
    """(phase index, {src: seq} the scheduler heard in their slots, {(src, seq)} collisions)."""
    i = _int(m, "i", 1)
    sent = _items(m.get("sent"), dict, "sent")
    if not all(_is_id(k) and _is_int(v) for k, v in sent.items()):
        raise CtrlError("bad sent")
    coll = _items(m.get("coll", []), list, "coll")
    if not all(isinstance(c, list) and len(c) == 2 and _is_id(c[0]) and _is_int(c[1]) for c in coll):
        raise CtrlError("bad coll")
    return i, dict(sent), {(a, b) for a, b in coll}


def drop_from(m: dict) -> tuple[int, str | None]:
    """(dropped UAV, cause)."""
    return _int(m, "uav", 1, MAX_ID), _text(m.get("cause"), "cause")


def stop_from(m: dict) -> str | None:
    """The stop reason."""
    return _text(m.get("reason"), "reason")


def sched_cmd_from(m: dict) -> tuple[str, Any]:
    """A scheduler command, checked: (op, the value of its ``*_from``)."""
    op = _op(m, SCHED_OPS)
    return op, {"phase": phase_from, "grant": grant_from, "close": close_from, "drop": drop_from,
                "stop": stop_from}[op](m)


# ------------------------------------------------------------------ uav -> scheduler
_REPORT_FIELDS = [f.name for f in dataclasses.fields(PhaseReport)]
# PhaseReport field -> check (value -> bool)
_REPORT_CHECK = {
    "uav": _is_id, "phase": lambda v: _is_int(v, 1),
    "begin_s": lambda v: _finite(v, 0.0), "end_s": lambda v: _finite(v, 0.0), "cpu_s": lambda v: _finite(v, 0.0),
    "sent_bytes": _is_int, "iteration": _is_int,
    "layer": lambda v: v is None or _is_int(v, 0, MAX_ID),
    "cost": lambda v: v is None or _finite(v, -math.inf),
    "initialised": lambda v: isinstance(v, bool), "pending_init": lambda v: isinstance(v, bool),
    "stopped": lambda v: isinstance(v, bool), "pending_fix": lambda v: isinstance(v, bool),
    "settled": lambda v: isinstance(v, bool),
}


def _finite(v: object, lo: float) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= lo


def report_fields(r: PhaseReport) -> dict:
    return {"r": [getattr(r, k) for k in _REPORT_FIELDS]}


def report_from(m: dict) -> PhaseReport:
    vals = m.get("r")
    if not isinstance(vals, list) or len(vals) != len(_REPORT_FIELDS):
        raise CtrlError("bad report")
    for k, v in zip(_REPORT_FIELDS, vals):
        if not _REPORT_CHECK[k](v):
            raise CtrlError(f"bad report: {k}")
    return PhaseReport(**dict(zip(_REPORT_FIELDS, vals)))


@dataclasses.dataclass(frozen=True)
class Begun:
    uav: int
    i: int
    send: bool
    bytes: int
    seq: int | None


def uav_msg_from(m: dict, what: str) -> tuple[int, int, Begun | PhaseReport]:
    """A message on ``ctrl/uav/<id>/<what>``: (uav, phase index, :class:`Begun` | PhaseReport).
    The op must be the key's ``what``."""
    if what not in UAV_OPS or m.get("op") != what:
        raise CtrlError(f"op {str(m.get('op'))[:20]!r} on a {what!r} key")
    uav, i = _int(m, "uav", 1, MAX_ID), _int(m, "i", 1)
    if what == "report":
        r = report_from(m)
        if r.uav != uav or r.phase != i:
            raise CtrlError("bad report: uav or phase differ from the message's")
        return uav, i, r
    send = m.get("send")
    seq = m.get("seq")
    if not isinstance(send, bool) or not (seq is None or _is_int(seq)) or (send and seq is None):
        raise CtrlError("bad begun")
    return uav, i, Begun(uav, i, send, _int(m, "bytes"), seq)


# ------------------------------------------------------------------ queries
@dataclasses.dataclass(frozen=True)
class Query:
    op: str
    uav: int
    pid: int | None
    host: str | None


def query_from(m: dict) -> Query:
    """A register / ready request."""
    op = _op(m, QUERY_OPS)
    pid = m.get("pid")
    if not (pid is None or _is_int(pid, 1, MAX_ID)):
        raise CtrlError("bad pid")
    return Query(op, _int(m, "uav", 1, MAX_ID), pid, _text(m.get("host"), "host"))


def reply_from(m: dict, op: str) -> dict:
    """The scheduler's answer to a ``op`` query: {ok, error} or, for register, {ok, scenario, n}."""
    ok = m.get("ok")
    if not isinstance(ok, bool):
        raise CtrlError("bad reply")
    if not ok:
        err = m.get("error")
        return {"ok": False, "error": err[:MAX_TEXT] if isinstance(err, str) else "no reason given"}
    if op == "register":
        scen = m.get("scenario")
        if not isinstance(scen, str) or len(scen) > MAX_CTRL_BYTES:
            raise CtrlError("bad register reply: scenario")
        return {"ok": True, "scenario": scen, "n": _int(m, "n", 1, MAX_ID)}
    return {"ok": True}
