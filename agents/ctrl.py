"""Control-plane messages (DESIGN.md "Radio plane and control plane"): msgpack maps.

Scheduler -> all, on one key (``ctrl/sched/cmd``) so that one publisher keeps them in
order: ``phase`` (index, kind, active, slots, virtual start), ``grant`` (one per TDMA
slot that has a transmitter), ``close`` (who really transmitted, and which radio
messages were collisions), ``drop`` (a node left the schedule), ``stop``.
UAV -> scheduler: ``begun`` (computed; will it transmit, how many bytes) and ``report``
(its :class:`PhaseReport`). Registration and readiness are queries, so the sender knows
they arrived. Malformed control messages raise :class:`CtrlError`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import msgpack

from uavrel.schemes.node import Phase, PhaseReport


class CtrlError(ValueError):
    """Bytes that are not a valid control message."""


def pack(op: str, **fields: Any) -> bytes:
    return msgpack.packb({"op": op, **fields}, use_bin_type=True)


def unpack(data: bytes) -> dict:
    try:
        m = msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several types on garbage
        raise CtrlError(f"not msgpack: {type(exc).__name__}") from None
    if not isinstance(m, dict) or not isinstance(m.get("op"), str):
        raise CtrlError("not a control message")
    return m


def phase_fields(p: Phase, virtual_ms: float) -> dict:
    return {"i": p.index, "kind": p.kind, "active": list(p.active),
            "slots": {int(k): int(v) for k, v in p.slots.items()}, "vms": float(virtual_ms)}


def phase_from(m: dict) -> tuple[Phase, float]:
    try:
        slots = {int(k): int(v) for k, v in dict(m["slots"]).items()}
        return Phase(int(m["i"]), str(m["kind"]), tuple(int(a) for a in m["active"]), slots), float(m["vms"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CtrlError(f"bad phase message: {exc}") from None


_REPORT_FIELDS = [f.name for f in dataclasses.fields(PhaseReport)]


def report_fields(r: PhaseReport) -> dict:
    return {"r": [getattr(r, k) for k in _REPORT_FIELDS]}


def report_from(m: dict) -> PhaseReport:
    vals = m.get("r")
    if not isinstance(vals, list) or len(vals) != len(_REPORT_FIELDS):
        raise CtrlError("bad report")
    try:
        return PhaseReport(**dict(zip(_REPORT_FIELDS, vals)))
    except TypeError as exc:
        raise CtrlError(f"bad report: {exc}") from None
