"""The per-packet and per-phase trace records of an agent and the scheduler, one writer per kind.

Both executors write these records through the same classes (an agent's and the scheduler's),
so each kind has one field set, given here; :func:`uavrel.runtime.record.run_record`, the
summary, the report and the fault checker (:mod:`uavrel.faults`) read them. A field a record
does not have is left out rather than written as null (a drop of bytes that never decoded has
no ``seq``; a message that never arrived has no ``bytes``), so ``"seq" in rec`` tells them apart.

Fields, besides ``ev`` and ``w_ns`` (wall time, added by the trace):

========== =================================================================================
sent       uav, type, seq, phase, slot, bytes, tv_ms (virtual send time)
recv       uav, src, type, seq, phase, bytes, delay_ms (link model), tv_ms (virtual arrival),
           lat_wall_ms (wall latency through the transport)
drop       [uav], cause, and what is known of the message: src, type, seq, phase, bytes,
           detail, key
ctrl       dir (rx / tx), op, bytes, [phase]
state      uav, phase, kind, active, iteration, cost, begin_ms, cpu_ms, end_ms, stopped, layer,
           initialised, vms, t, q (the pose after the phase)
exit       uav, reason, and whatever explains it
collision  src, seq, phase, open_slot (the scheduler's MAC record)
duplicate  src, seq, phase
dead       uav, cause, phase
========== =================================================================================

The records of a process's life (``ready``, ``final``, ``register``, ``sched_start`` ...) are
written where they happen, one place each; so are an online run's (``motion.periods``): the
agent's ``period_end`` (how its estimator ended a period: the fields of ``final`` that describe the
estimate, its local graph's ``edges`` and ``period``) and the scheduler's ``period`` (period, phase, virtual_ms: the
``period`` phase that starts it).
"""

from __future__ import annotations

from typing import Any, Literal

from uavrel.runtime.tracing import Trace


class AgentEvents:
    """The records of one UAV's agent."""

    def __init__(self, trace: Trace, uav: int) -> None:
        self.trace = trace
        self.uav = uav

    def sent(self, kind: str, seq: int | None, phase: int, slot: int, n_bytes: int, tv_ms: float) -> None:
        self.trace.write("sent", uav=self.uav, type=kind, seq=seq, phase=phase, slot=slot, bytes=n_bytes,
                         tv_ms=tv_ms)

    def recv(self, src: int, kind: str, seq: int, phase: int, n_bytes: int, delay_ms: float, tv_ms: float,
             lat_wall_ms: float) -> None:
        self.trace.write("recv", uav=self.uav, src=src, type=kind, seq=seq, phase=phase, bytes=n_bytes,
                         delay_ms=delay_ms, tv_ms=tv_ms, lat_wall_ms=lat_wall_ms)

    def drop(self, cause: str, *, src: int | None = None, kind: str | None = None, seq: int | None = None,
             phase: int | None = None, n_bytes: int | None = None, detail: object = None,
             key: str | None = None) -> None:
        """A message not delivered to this UAV's node, with ``cause`` and what is known of it."""
        rec: dict[str, Any] = {"uav": self.uav, "cause": cause}
        if src is not None:         # field by field: a swarm's drops are mostly out of radio range
            rec["src"] = src
        if kind is not None:
            rec["type"] = kind
        if seq is not None:
            rec["seq"] = seq
        if phase is not None:
            rec["phase"] = phase
        if n_bytes is not None:
            rec["bytes"] = n_bytes
        if detail is not None:
            rec["detail"] = str(detail)[:200]
        if key is not None:
            rec["key"] = key[:200]
        self.trace.write("drop", **rec)

    def ctrl(self, direction: Literal["rx", "tx"], op: str, n_bytes: int, phase: int | None = None) -> None:
        if phase is None:
            self.trace.write("ctrl", dir=direction, op=op, bytes=n_bytes)
        else:
            self.trace.write("ctrl", dir=direction, op=op, bytes=n_bytes, phase=phase)

    def state(self, fields: dict[str, Any], pose: dict[str, Any]) -> None:
        """The node after a phase: the report's fields (module docstring) and its pose."""
        self.trace.write("state", uav=self.uav, **fields, **pose)

    def exit(self, reason: str, **extra: Any) -> None:
        self.trace.write("exit", uav=self.uav, reason=reason, **extra)


class SchedulerEvents:
    """The scheduler's per-packet records."""

    def __init__(self, trace: Trace) -> None:
        self.trace = trace

    def drop(self, cause: str, key: str, n_bytes: int, detail: object) -> None:
        self.trace.write("drop", cause=cause, key=str(key)[:200], bytes=n_bytes, detail=str(detail)[:200])

    def collision(self, src: int, seq: int, phase: int, open_slot: int | None) -> None:
        self.trace.write("collision", src=src, seq=seq, phase=phase, open_slot=open_slot)

    def duplicate(self, src: int, seq: int, phase: int) -> None:
        self.trace.write("duplicate", src=src, seq=seq, phase=phase)

    def dead(self, uav: int, cause: str, phase: int | None) -> None:
        self.trace.write("dead", uav=uav, cause=cause, phase=phase)
