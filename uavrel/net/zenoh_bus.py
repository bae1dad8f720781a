"""The only module that imports zenoh: session config, open with retry, one inbox per process.

Facts behind the choices are in ``../shared/ZENOH.md``: multicast scouting off, shared
memory off, explicit endpoints (never the default ``tcp/[::]``), the session closed in
``close()`` / ``with`` (a process with a callback subscriber otherwise hangs at exit), and
callbacks that do nothing but hand the sample to one bounded queue, so a slow consumer
never blocks the session's receive path. Each process runs one loop over
:meth:`Bus.recv`; everything it hears (samples, liveliness changes, queries) arrives
there in arrival order with the local wall time of arrival. It implements
:class:`uavrel.net.bus.Bus`, as the in-memory :class:`uavrel.net.bus.MemoryBus` does.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass, field
from collections.abc import Callable
from typing import Any

import zenoh

from uavrel.clock import sleep_s, wall_time_ns
from uavrel.net import auth
from uavrel.net.bus import Event
from uavrel.net.inbox import Inbox

log = logging.getLogger(__name__)

#: Fold Zenoh's thread pools into one (ZENOH.md section 7): fewer threads per UAV process.
SMALL_RUNTIME = "(rx:(handover:app),acc:(handover:app),tx:(handover:app),net:(handover:app))"


class BusError(RuntimeError):
    """A Zenoh session could not be opened or used; the message is one line."""


class BusConfigError(BusError, ValueError):
    """A mode or endpoint that cannot be used (a user's mistake)."""


@dataclass(frozen=True)
class BusConfig:
    """How one process joins the run's Zenoh network."""

    mode: str = "client"                       # "client" | "router" | "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    lease_ms: int | None = None                # link lease: how fast a frozen process is declared dead
    adminspace: bool = False                   # routers: needed to read back the real listen locator
    scouting_delay_ms: int = 100               # a router's open waits this long (default 500)
    connect_timeout_ms: int | None = None
    # authentication and access control (uavrel/net/auth.py, docs/RUNTIME.md "Threat model")
    usrpwd: str | None = None                  # JSON of transport/auth/usrpwd: {user, password[, dictionary_file]}
    access_control: str | None = None          # JSON of a router's access_control
    zid: str | None = None                     # a fixed Zenoh id (the scheduler's, named by other hosts' ACLs)
    mac_key: bytes | None = field(default=None, repr=False)   # sign every put/query/reply; drop what fails

    def __post_init__(self) -> None:
        if self.mode not in ("client", "router", "peer"):
            raise BusConfigError(f"zenoh mode {self.mode!r}: expected client, router or peer")
        for ep in (*self.listen, *self.connect):
            if not isinstance(ep, str) or "/" not in ep:
                raise BusConfigError(f"zenoh endpoint {ep!r}: expected e.g. tcp/127.0.0.1:7447")


def make_config(cfg: BusConfig) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(cfg.mode))
    c.insert_json5("listen/endpoints", json.dumps(list(cfg.listen)))
    c.insert_json5("connect/endpoints", json.dumps(list(cfg.connect)))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("transport/shared_memory/enabled", "false")
    c.insert_json5("scouting/delay", str(int(cfg.scouting_delay_ms)))
    if cfg.lease_ms:
        c.insert_json5("transport/link/tx/lease", str(int(cfg.lease_ms)))
    if cfg.adminspace:
        c.insert_json5("adminspace/enabled", "true")
    if cfg.connect_timeout_ms is not None:
        c.insert_json5("connect/timeout_ms", str(int(cfg.connect_timeout_ms)))
    if cfg.zid is not None:
        c.insert_json5("id", json.dumps(cfg.zid))
    if cfg.usrpwd is not None:
        c.insert_json5("transport/auth/usrpwd", cfg.usrpwd)
    if cfg.access_control is not None:
        c.insert_json5("access_control", cfg.access_control)
    # reliable delivery of BLOCK puts under CPU contention (ZENOH.md section 8/10)
    c.insert_json5("transport/link/tx/queue/congestion_control/drop/wait_before_drop", "20000")
    return c


class ZenohBus:
    """One Zenoh session and the declarations of one process, feeding one bounded inbox."""

    def __init__(self, session: zenoh.Session, inbox_size: int = 100_000, mac_key: bytes | None = None,
                 direct: bool = True) -> None:
        """``direct``: the handlers run on the session's receive thread (:func:`direct`); a router's
        session (the scheduler's) keeps a Python thread per entity, since its receive threads
        forward every client's messages to the other clients, and a handler of its own waiting
        there for this process's GIL would hold that forwarding up."""
        self.session = session
        self._handler = direct_handler if direct else _indirect
        self.inbox: Inbox[Event] = Inbox(maxsize=inbox_size)
        self.overflow = 0
        #: with a run key, every put, query and reply carries auth.tag in its attachment and
        #: whatever arrives without a valid one is dropped here and counted
        self.mac_key = mac_key
        self.unauthenticated = 0
        self._wake_all = True          # does a quiet sample wake the current wait (recv)?
        self._entities: list[Any] = []
        self._publishers: dict[str, Any] = {}
        self._closed = False

    # --------------------------------------------------------------- feeding the inbox
    def _push(self, ev: Event, wake: bool = True) -> None:
        """Append ``ev`` to the inbox (counted in ``overflow`` and dropped when it is full), and wake
        a :meth:`recv` waiting on it unless ``wake`` is False and that wait did not ask for every
        event (``recv(..., wake_all=False)``): the event then waits, in its place in arrival order,
        until the next waking event or a wait that asks for every event takes it."""
        if not self.inbox.put(ev, wake or self._wake_all):
            self.overflow += 1

    def _authentic(self, key: str, payload: bytes, attachment: Any) -> bool:
        if self.mac_key is None:
            return True
        if auth.tag_ok(self.mac_key, key, payload, attachment.to_bytes() if attachment is not None else None):
            return True
        self.unauthenticated += 1
        return False

    def _tag(self, key: str, payload: bytes) -> bytes | None:
        return auth.tag(self.mac_key, key, payload) if self.mac_key is not None else None

    def _on_sample(self, s: zenoh.Sample, wake: bool = True) -> None:
        if s.kind == zenoh.SampleKind.PUT:
            key, payload = str(s.key_expr), s.payload.to_bytes()
            if self._authentic(key, payload, s.attachment):
                self._push(Event("sample", key, payload, rx_wall_ns=wall_time_ns()), wake)

    def _on_quiet_sample(self, s: zenoh.Sample) -> None:
        self._on_sample(s, wake=False)

    def _on_alive(self, s: zenoh.Sample) -> None:
        self._push(Event("alive", str(s.key_expr), alive=s.kind == zenoh.SampleKind.PUT, rx_wall_ns=wall_time_ns()))

    def _on_query(self, q: zenoh.Query) -> None:
        payload = q.payload.to_bytes() if q.payload is not None else b""
        key = str(q.key_expr)
        if self._authentic(key, payload, q.attachment):
            self._push(Event("query", key, payload, rx_wall_ns=wall_time_ns(), query=q, reply_key=self.mac_key))
        else:
            q.__exit__()       # finish it at once: no answer for an unauthenticated query

    # ------------------------------------------------------------------ declarations
    def subscribe(self, keyexpr: str, wake: bool = True) -> None:
        """Subscribe to ``keyexpr``. ``wake=False``: a sample on it does not wake a :meth:`recv` that
        waits with ``wake_all=False``; it waits in the inbox, in arrival order, until the next
        waking event does. For samples the process only stores until a later event needs them (an
        agent's radio messages until the phase's ``close``): each would otherwise cost the process
        a wake-up of its main thread, on a host where every core is busy."""
        cb = self._on_sample if wake else self._on_quiet_sample
        self._entities.append(self.session.declare_subscriber(keyexpr, self._handler(cb)))

    def subscribe_liveliness(self, keyexpr: str, history: bool = True) -> None:
        self._entities.append(self.session.liveliness().declare_subscriber(keyexpr, self._handler(self._on_alive),
                                                                           history=history))

    def declare_queryable(self, keyexpr: str) -> None:
        self._entities.append(self.session.declare_queryable(keyexpr, self._handler(self._on_query)))

    def declare_token(self, key: str) -> None:
        self._entities.append(self.session.liveliness().declare_token(key))

    def alive_now(self, keyexpr: str, timeout_s: float = 1.0) -> list[str]:
        """Keys of the liveliness tokens that exist now."""
        return [str(r.ok.key_expr) for r in self.session.liveliness().get(keyexpr, timeout=timeout_s) if r.ok]

    # ------------------------------------------------------------------------ output
    def put(self, key: str, payload: bytes, block: bool = True, express: bool = True) -> None:
        """Publish ``payload`` on ``key`` (BLOCK: never silently dropped by a full queue)."""
        pub = self._publishers.get(key)
        if pub is None:
            pub = self.session.declare_publisher(
                key,
                encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema("msgpack"),
                congestion_control=zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP,
                express=express,
            )
            self._publishers[key] = pub
        pub.put(payload, attachment=self._tag(key, payload))

    def query(self, key: str, payload: bytes, timeout_s: float = 2.0) -> list[bytes]:
        """Ask the queryable(s) on ``key``; the replies' payloads (possibly none)."""
        out = []
        for r in self.session.get(key, payload=payload, attachment=self._tag(key, payload), timeout=timeout_s):
            if r.ok is not None:
                data = r.ok.payload.to_bytes()
                if self._authentic(str(r.ok.key_expr), data, r.ok.attachment):
                    out.append(data)
        return out

    def reply(self, ev: Event, key: str, payload: bytes) -> None:
        """Answer a query event on the concrete ``key`` and finish it."""
        tag = auth.tag(ev.reply_key, key, payload) if ev.reply_key is not None else None
        with ev.query as q:
            q.reply(key, payload, attachment=tag)

    def recv(self, timeout_s: float | None, wake_all: bool = True) -> Event | None:
        """The oldest event of the inbox, waiting up to ``timeout_s`` for one (None: it timed out).
        ``wake_all=False``: a sample of a ``wake=False`` subscription that arrives during the wait
        does not end it (one already waiting in the inbox is returned at once, as any event)."""
        self._wake_all = wake_all
        return self.inbox.get(timeout_s)

    # ------------------------------------------------------------------------- admin
    def locators(self, timeout_s: float = 2.0) -> list[str]:
        """The endpoints this session really listens on (needs ``adminspace``)."""
        zid = str(self.session.zid())
        for attempt in range(5):
            try:
                for rep in self.session.get(f"@/{zid}/**", timeout=timeout_s):
                    if rep.ok is not None and str(rep.ok.key_expr).endswith(("/router", "/peer")):
                        return list(json.loads(rep.ok.payload.to_string())["locators"])
            except BaseException as exc:  # noqa: BLE001
                # zenoh 1.10 sometimes panics while building the admin-space reply right after
                # open ("index out of bounds"); pyo3 raises PanicException, a BaseException.
                if type(exc).__name__ != "PanicException":
                    raise
                log.warning("admin-space query panicked (attempt %d); retrying", attempt + 1)
            sleep_s(0.1)
        return []

    def zid(self) -> str:
        return str(self.session.zid())

    # --------------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Undeclare everything and close the session; idempotent."""
        if self._closed:
            return
        self._closed = True
        for e in reversed(self._entities):
            try:
                e.undeclare()
            except Exception:  # already gone with a dead link; closing must not fail
                log.debug("undeclare failed", exc_info=True)
        for p in self._publishers.values():
            try:
                p.undeclare()
            except Exception:
                log.debug("publisher undeclare failed", exc_info=True)
        self.session.close()

    def __enter__(self) -> "ZenohBus":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _indirect(fn: Callable[[Any], None]) -> Callable[[Any], None]:
    """A plain callable: Zenoh runs it on a Python thread of the entity's own, fed by a FIFO."""
    return fn


def direct_handler(fn: Callable[[Any], None]) -> zenoh.handlers.Callback:
    """``fn`` as a handler that runs on the session's own receive thread (ZENOH.md section 4, handler
    table: ``indirect=False``), not on a Python thread of its own fed by a FIFO (the plain-callable
    default). Why: an agent has one entity per in-range UAV's radio key (about 40 at paper-100), and
    with the default each received message cost a wake-up of that entity's thread on top of the main
    thread's (and each entity a thread to start, a thread to join at close); the handlers here do
    nothing but check a tag and push onto :attr:`ZenohBus.inbox`, so holding the receive path while
    they run costs it microseconds. It also leaves no non-daemon callback thread that could hang an
    exit (ZENOH.md section 3)."""
    return zenoh.handlers.Callback(fn, indirect=False)


#: Sessions this process has opened through :func:`open_bus`. Zenoh's runtime threads outlive a
#: closed session and a forked child would hang in its own open (ZENOH.md), so the supervisor asks
#: (``uavrel.runtime.procs.zenoh_session_open``, beside zenoh's thread names) before it forks.
sessions_opened = 0


def open_bus(cfg: BusConfig, attempts: int = 50, retry_s: float = 0.1) -> ZenohBus:
    """Open a session, retrying while the router is not up yet (a client fails at once)."""
    global sessions_opened
    zenoh.init_log_from_env_or("error")
    conf = make_config(cfg)
    last: Exception | None = None
    for _ in range(max(1, attempts)):
        try:
            session = zenoh.open(conf)
            sessions_opened += 1
            return ZenohBus(session, mac_key=cfg.mac_key, direct=cfg.mode != "router")
        except Exception as exc:  # zenoh.ZError; the router may not listen yet
            last = exc
            sleep_s(retry_s)
            conf = make_config(cfg)   # a Config is consumed by open
    raise BusError(f"cannot open zenoh session ({cfg.mode}, connect={list(cfg.connect)}) in {attempts} attempts: "
                   f"{zenoh_message(last)}")


def zenoh_message(exc: BaseException | None) -> str:
    """Zenoh's error text without the Rust source location it ends with (`` at /root/...rs:447.``)."""
    return re.sub(r"\s+at\s+\S+\.rs:\d+\.?\s*$", "", str(exc)).strip()
