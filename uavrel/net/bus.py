"""The bus an agent and the scheduler talk over, and its in-memory implementation.

The agent (:mod:`uavrel.runtime.agent`) and the scheduler (:mod:`uavrel.runtime.scheduler`)
are written against :class:`Bus` only: subscriptions, liveliness tokens, one queryable, puts,
queries and one inbox of :class:`Event` in arrival order. Two implementations:

* :class:`uavrel.net.zenoh_bus.ZenohBus`: one Zenoh session per process (``uavrel swarm up``);
* :class:`MemoryBus` on a :class:`MemoryHub`: every endpoint in one process, delivery in one
  FIFO in put order, so a run repeats exactly (``uavrel sim``).

The hub delivers like the Zenoh network does: a put reaches every endpoint with a matching
subscription (the sender's own included), a liveliness subscriber hears tokens appear and
disappear, a query reaches the queryable and returns its replies. What a receiver makes of a
radio message (loss, range, collisions) is the receiver's link model in both, not the bus.

The hub keeps a clock of its own (:class:`MemoryClock`) that the endpoints read instead of the
wall clock: it advances only when an endpoint waits on an idle hub, by the time it asked to
wait, so timeouts fire (a UAV that never answers is dropped) without real waiting.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import zenoh

from uavrel.clock import wall_time_ns


@dataclass
class Event:
    """One thing an endpoint heard: a ``sample`` (a put), an ``alive`` change or a ``query``.

    ``memo`` holds what a receiver derived from the payload (the decoded radio envelope): the
    in-memory hub hands the same event to every subscriber, so it is decoded once per put."""

    kind: str                 # "sample" | "alive" | "query"
    key: str
    payload: bytes = b""
    alive: bool = True        # for "alive": PUT (True) or DELETE (False)
    rx_wall_ns: int = 0
    query: Any = field(default=None, repr=False)
    reply_key: bytes | None = field(default=None, repr=False)   # for "query": sign the reply with it
    memo: dict = field(default_factory=dict, repr=False, compare=False)


def memo(ev: Event, name: str, parse: Callable[[bytes], object],
         errors: type[Exception] | tuple[type[Exception], ...]) -> Any:
    """``parse(ev.payload)``, computed once per event and name (its ``errors`` too, raised again):
    what every receiver of one put reads from it is the same, so the in-memory hub's subscribers
    share the work. ``parse`` must be pure and its result must not be changed by a receiver."""
    got = ev.memo.get(name, _MISSING)
    if got is _MISSING:
        try:
            got = parse(ev.payload)
        except errors as exc:
            got = exc
        ev.memo[name] = got
    if isinstance(got, errors):
        raise got
    return got


_MISSING = object()


class Bus(Protocol):
    """What an endpoint of the run can do; both implementations provide exactly this."""

    overflow: int

    def subscribe(self, keyexpr: str, wake: bool = True) -> None: ...
    def subscribe_liveliness(self, keyexpr: str, history: bool = True) -> None: ...
    def declare_queryable(self, keyexpr: str) -> None: ...
    def declare_token(self, key: str) -> None: ...
    def put(self, key: str, payload: bytes, block: bool = True, express: bool = True) -> None: ...
    def query(self, key: str, payload: bytes, timeout_s: float = 2.0) -> list[bytes]: ...
    def reply(self, ev: Event, key: str, payload: bytes) -> None: ...
    def recv(self, timeout_s: float | None) -> Event | None: ...
    def zid(self) -> str: ...
    def close(self) -> None: ...


class MemoryClock:
    """Seconds since the epoch, starting at the time the hub was made; it moves only when an
    endpoint waits on an idle hub. (On the epoch's scale, as a swarm's time stamps are, so a time
    stamp on the wire is as many bytes as a swarm's: msgpack packs an integer by its size.)"""

    def __init__(self) -> None:
        self.t_s = wall_time_ns() / 1e9

    def __call__(self) -> float:
        return self.t_s

    def ns(self) -> int:
        return int(self.t_s * 1e9)

    def advance(self, dt_s: float) -> None:
        self.t_s += max(dt_s, 0.0)


#: An endpoint's event handler on the hub: returns non-None when the endpoint is done (it
#: exited: its bus is closed and its tokens disappear).
Handler = Callable[[Event], object]


class MemoryHub:
    """Routes puts, tokens and queries among the :class:`MemoryBus` endpoints of one process.

    Endpoints that registered a handler (:meth:`MemoryBus.attach`) are driven by the hub: it
    calls the handler for each event of theirs in FIFO order. An endpoint without a handler (the
    scheduler) pulls its events with :meth:`MemoryBus.recv`, which runs the hub until an event
    of its own comes up."""

    def __init__(self) -> None:
        self.clock = MemoryClock()
        self.endpoints: list[MemoryBus] = []
        self.fifo: deque[tuple[MemoryBus, Event]] = deque()
        self.tokens: dict[str, MemoryBus] = {}
        self._match: dict[tuple[str, str], bool] = {}
        self._fanout: dict[str, list[MemoryBus]] = {}
        self.delivered = 0

    def bus(self, name: str) -> "MemoryBus":
        b = MemoryBus(self, name)
        self.endpoints.append(b)
        self._fanout.clear()
        return b

    # ---------------------------------------------------------------- matching
    def matches(self, keyexpr: str, key: str) -> bool:
        k = (keyexpr, key)
        hit = self._match.get(k)
        if hit is None:
            hit = self._match[k] = zenoh.KeyExpr(keyexpr).intersects(zenoh.KeyExpr(key))
        return hit

    def _subscribers(self, key: str) -> list["MemoryBus"]:
        subs = self._fanout.get(key)
        if subs is None:
            subs = self._fanout[key] = [b for b in self.endpoints if not b.closed
                                        and any(self.matches(s, key) for s in b.subs)]
        return subs

    # ---------------------------------------------------------------- delivery
    def publish(self, key: str, payload: bytes) -> None:
        ev = Event("sample", key, payload, rx_wall_ns=self.clock.ns())
        for b in self._subscribers(key):
            self.fifo.append((b, ev))

    def liveliness(self, key: str, alive: bool, only: "MemoryBus | None" = None) -> None:
        for b in ([only] if only is not None else self.endpoints):
            if not b.closed and any(self.matches(s, key) for s in b.live_subs):
                self.fifo.append((b, Event("alive", key, alive=alive, rx_wall_ns=self.clock.ns())))

    def query(self, key: str, payload: bytes) -> list[bytes]:
        """Every queryable on ``key`` answers at once (its handler runs now, in the caller)."""
        replies: list[bytes] = []
        for b in list(self.endpoints):
            if not b.closed and any(self.matches(q, key) for q in b.queryables) and b.on_query is not None:
                b.on_query(Event("query", key, payload, rx_wall_ns=self.clock.ns(), query=replies))
        return replies

    def step(self) -> "tuple[MemoryBus, Event] | None":
        """Deliver the next event to a driven endpoint, or return it (for a pulling endpoint)."""
        while self.fifo:
            b, ev = self.fifo.popleft()
            if b.closed:
                continue
            self.delivered += 1
            if b.handler is None:
                return b, ev
            if b.handler(ev) is not None:
                b.close()
        return None

    def run(self) -> None:
        """Deliver until nothing is queued (events for pulling endpoints wait in their inbox)."""
        while (got := self.step()) is not None:
            got[0].inbox.append(got[1])


class MemoryBus:
    """One endpoint of a :class:`MemoryHub`; the same calls as a Zenoh session's bus."""

    def __init__(self, hub: MemoryHub, name: str) -> None:
        self.hub = hub
        self.name = name
        self.subs: list[str] = []
        self.live_subs: list[str] = []
        self.queryables: list[str] = []
        self.my_tokens: list[str] = []
        self.inbox: deque[Event] = deque()
        self.handler: Handler | None = None
        self.on_query: Callable[[Event], object] | None = None
        self.overflow = 0
        self.closed = False

    def attach(self, handler: Handler, on_query: Callable[[Event], object] | None = None) -> None:
        """Let the hub drive this endpoint: ``handler`` gets each of its events."""
        self.handler = handler
        self.on_query = on_query

    def serve_queries(self, on_query: Callable[[Event], object]) -> None:
        """A pulling endpoint answers queries at once through ``on_query`` (a queryable)."""
        self.on_query = on_query

    # ------------------------------------------------------------ declarations
    def subscribe(self, keyexpr: str, wake: bool = True) -> None:
        """``wake`` is a Zenoh session's matter (:meth:`uavrel.net.zenoh_bus.ZenohBus.subscribe`): the
        hub delivers every event in one FIFO and wakes no thread."""
        self.subs.append(keyexpr)
        self.hub._fanout.clear()

    def subscribe_liveliness(self, keyexpr: str, history: bool = True) -> None:
        self.live_subs.append(keyexpr)
        if history:
            for key in self.hub.tokens:
                if self.hub.matches(keyexpr, key):
                    self.hub.fifo.append((self, Event("alive", key, alive=True, rx_wall_ns=self.hub.clock.ns())))

    def declare_queryable(self, keyexpr: str) -> None:
        self.queryables.append(keyexpr)

    def declare_token(self, key: str) -> None:
        self.hub.tokens[key] = self
        self.my_tokens.append(key)
        self.hub.liveliness(key, True)

    # ------------------------------------------------------------------ output
    def put(self, key: str, payload: bytes, block: bool = True, express: bool = True) -> None:
        self.hub.publish(key, bytes(payload))

    def query(self, key: str, payload: bytes, timeout_s: float = 2.0) -> list[bytes]:
        return self.hub.query(key, bytes(payload))

    def reply(self, ev: Event, key: str, payload: bytes) -> None:
        ev.query.append(bytes(payload))

    def recv(self, timeout_s: float | None) -> Event | None:
        """The next event of this endpoint, running the hub meanwhile; on an idle hub nothing can
        come, so the hub's clock moves on by ``timeout_s`` and None is returned."""
        while not self.inbox:
            got = self.hub.step()
            if got is None:
                self.hub.clock.advance(timeout_s or 0.0)
                return None
            got[0].inbox.append(got[1])
        return self.inbox.popleft()

    def zid(self) -> str:
        return f"mem-{self.name}"

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.hub._fanout.clear()
        for key in self.my_tokens:
            if self.hub.tokens.get(key) is self:
                del self.hub.tokens[key]
                self.hub.liveliness(key, False)
