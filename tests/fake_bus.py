"""A stand-in for :class:`uavrel.net.bus.Bus` in tests that drive an agent's handlers directly:
what the handlers put is recorded instead of sent, so a test reads exactly what the agent said."""

from __future__ import annotations

from uavrel.net.bus import Event


class FakeBus:
    """What the handlers use of a Bus: puts are recorded; a query is answered on the event."""

    def __init__(self) -> None:
        self.puts: list[tuple[str, bytes]] = []
        self.overflow = 0

    def put(self, key: str, payload: bytes, **_kw) -> None:
        self.puts.append((key, payload))

    def reply(self, ev: Event, key: str, payload: bytes) -> None:
        with ev.query as q:
            q.reply(key, payload)
