"""Real Zenoh on loopback: router + client through the one adapter module."""

from __future__ import annotations

import pytest

from uavrel.net.zenoh_bus import BusConfig, BusError, open_bus


def _next(bus, kind, timeout_s=5.0):
    for _ in range(200):
        ev = bus.recv(timeout_s / 200)
        if ev is not None and ev.kind == kind:
            return ev
    raise AssertionError(f"no {kind} event")


def test_router_client_pubsub_query_liveliness():
    with open_bus(BusConfig("router", listen=("tcp/127.0.0.1:0",), adminspace=True)) as r:
        locs = r.locators()
        assert locs and all("127.0.0.1" in x for x in locs)
        r.subscribe("uavrel/t/**")
        r.subscribe_liveliness("uavrel/t/alive/*")
        r.declare_queryable("uavrel/t/q")
        with open_bus(BusConfig("client", connect=tuple(locs))) as c:
            c.declare_token("uavrel/t/alive/3")
            ev = _next(r, "alive")
            assert ev.key == "uavrel/t/alive/3" and ev.alive
            c.put("uavrel/t/radio/3/state", b"\x00\x01garbage")
            ev = _next(r, "sample")
            assert ev.payload == b"\x00\x01garbage" and ev.rx_wall_ns > 0
        ev = _next(r, "alive")          # the client closed: its token is gone
        assert not ev.alive


def test_client_without_router_fails_with_one_line():
    with pytest.raises(BusError, match="cannot open zenoh session"):
        open_bus(BusConfig("client", connect=("tcp/127.0.0.1:1",)), attempts=2, retry_s=0.01)


def test_bad_config_rejected():
    with pytest.raises(BusError):
        BusConfig("mesh")
    with pytest.raises(BusError):
        BusConfig("client", connect=("127.0.0.1",))


def test_quiet_subscription_waits_in_order_for_a_waking_event():
    """A ``wake=False`` sample does not end a ``wake_all=False`` wait early: the wait returns it at
    its timeout, or, before the waking sample that came after it, once that one arrives; a
    ``wake_all=True`` wait returns it at once."""
    import threading
    import time

    def later(s, fn):
        t = threading.Timer(s, fn)
        t.start()
        return t

    with open_bus(BusConfig("router", listen=("tcp/127.0.0.1:0",), adminspace=True)) as r:
        locs = r.locators()
        with open_bus(BusConfig("client", connect=tuple(locs))) as c:
            c.subscribe("uavrel/t/radio/*", wake=False)
            c.subscribe("uavrel/t/cmd")
            time.sleep(0.3)                       # the declarations reach the router
            r.put("uavrel/t/radio/1", b"r1")
            time.sleep(0.3)
            assert c.recv(0.0, wake_all=False).payload == b"r1"    # already here: returned at once
            later(0.1, lambda: r.put("uavrel/t/radio/2", b"r2"))
            t0 = time.monotonic()
            assert c.recv(1.0, wake_all=False).payload == b"r2"    # at the timeout, not before
            assert time.monotonic() - t0 >= 0.95
            later(0.1, lambda: r.put("uavrel/t/radio/2", b"r3"))
            later(0.4, lambda: r.put("uavrel/t/cmd", b"c1"))
            t0 = time.monotonic()
            assert c.recv(5.0, wake_all=False).payload == b"r3"    # woken by the command
            assert 0.35 <= time.monotonic() - t0 < 4.0
            assert c.recv(1.0, wake_all=False).payload == b"c1"
            later(0.1, lambda: r.put("uavrel/t/radio/3", b"r4"))
            t0 = time.monotonic()
            assert c.recv(5.0, wake_all=True).payload == b"r4"     # a wait that asks for every event
            assert time.monotonic() - t0 < 4.0
