"""Authentication and access control (uavrel/net/auth.py, docs/RUNTIME.md "Threat model").

Fresh owner-only credentials per run; a router configured as the scheduler's refuses
sessions without them and holds every authenticated UAV to its own keys; unsigned
samples are dropped; registration needs the UAV's own key; an envelope whose source
differs from its key is neither a collision at the scheduler nor delivered by a UAV.
"""

from __future__ import annotations

import json
import os
import secrets
import stat
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest

from uavrel.lie import Pose
from uavrel.net import auth
from uavrel.net.codec import Envelope, encode
from uavrel.net.keys import Keys
from uavrel.net.bus import Event
from uavrel.net.zenoh_bus import BusConfig, BusError, open_bus
from uavrel.schemes.messages import StateRefresh

RUN = "authtest-1-abcdef"
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def creds(tmp_path):
    d = auth.generate(tmp_path, RUN, 5)
    return {w: auth.load(d / auth.cred_name(w)) for w in (auth.SCHED_USER, auth.ROUTER_USER, 3, 4, 5)}


def test_generate_owner_only_fresh_and_separate(tmp_path):
    d = auth.generate(tmp_path, RUN, 3)
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    files = sorted(p.name for p in d.iterdir())
    assert files == ["router.json", "sched.json", "tracker.json", "uav-001.json", "uav-002.json", "uav-003.json",
                     "users.txt"]
    for p in d.iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o600, p
    u1, u2, s = (auth.load(d / n) for n in ("uav-001.json", "uav-002.json", "sched.json"))
    assert u1.user == "uav-1" and u1.password != u2.password and u1.run_key == u2.run_key == s.run_key
    assert u1.uav_key != u2.uav_key and s.uav_keys == {1: u1.uav_key, 2: u2.uav_key, 3: s.uav_keys[3]}
    assert not u1.uav_keys and "uav_keys" not in json.loads((d / "uav-001.json").read_text())
    lines = (d / "users.txt").read_text().split()
    assert f"uav-1:{u1.password}" in lines and len(lines) == 6
    (tmp_path / "b").mkdir()
    other = auth.generate(tmp_path / "b", RUN, 3)
    assert auth.load(other / "uav-001.json").run_key != u1.run_key     # fresh per run
    with pytest.raises(auth.AuthError, match="exists already"):
        auth.generate(tmp_path, RUN, 3)
    os.chmod(d / "uav-001.json", 0o644)
    with pytest.raises(auth.AuthError, match="readable by others"):
        auth.load(d / "uav-001.json")
    with pytest.raises(auth.AuthError, match="no credentials file"):
        auth.find(tmp_path, 9)
    assert auth.find(tmp_path, 2, run_id=RUN).uav == 2
    with pytest.raises(auth.AuthError, match="not of UAV 2"):
        auth.find(tmp_path, 2, d / "uav-003.json", run_id=RUN)          # another UAV's file
    with pytest.raises(auth.AuthError, match="not of 'other-run'"):
        auth.find(tmp_path, auth.SCHED_USER, run_id="other-run")       # another run's file


def test_acl_gives_each_uav_only_its_own_keys():
    acl = auth.acl_config(RUN, 3)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    pol = {p["id"]: p for p in acl["policies"]}
    k = Keys(RUN)
    puts = [rules[r] for r in pol["uav-2"]["rules"] if "put" in rules[r]["messages"] and "ingress" in rules[r]["flows"]]
    assert [r["key_exprs"] for r in puts] == [[f"{k.base}/radio/2/*", f"{k.base}/ctrl/uav/2/*"]]
    # its slot grants: it may subscribe to and be sent its own, and no other UAV's
    grants = {(f, m, x) for r in acl["rules"] for f in r["flows"] for m in r["messages"] for x in r["key_exprs"]
              if "/grant/" in x and r["id"] in pol["uav-2"]["rules"]}
    assert grants == {("ingress", "declare_subscriber", k.sched_grant(2)), ("egress", "put", k.sched_grant(2))}
    assert not any(k.sched_grant(2) in rules[r]["key_exprs"] for r in pol["uav-3"]["rules"])
    listen_puts = {x for r in pol["listeners"]["rules"] for x in rules[r]["key_exprs"]
                   if "put" in rules[r]["messages"] and "ingress" in rules[r]["flows"]}
    assert listen_puts == set()
    every_key = {x for r in acl["rules"] for x in r["key_exprs"]}
    assert all(x.startswith(k.base + "/") for x in every_key)          # never the admin space @/**
    assert not any("upstream" == s["id"] for s in acl["subjects"])
    assert {"id": "upstream", "zids": ["abc1"]} in auth.acl_config(RUN, 3, upstream_zid="abc1")["subjects"]


def test_register_proof_binds_uav_op_pid_and_nonce(creds):
    s, u3, u4 = creds[auth.SCHED_USER], creds[3], creds[4]
    n = secrets.token_bytes(16)
    good = auth.register_proof(u3.uav_key, RUN, 3, "register", 77, n)
    assert auth.check_register(s, 3, "register", 77, n, good) is None
    assert auth.check_register(s, 4, "register", 77, n, good) is not None      # not UAV 4's
    assert auth.check_register(s, 3, "ready", 77, n, good) is not None
    assert auth.check_register(s, 3, "register", 78, n, good) is not None
    assert auth.check_register(s, 3, "register", 77, n, None) is not None
    forged = auth.register_proof(u4.uav_key, RUN, 3, "register", 77, n)       # UAV 4 claims to be 3
    assert auth.check_register(s, 3, "register", 77, n, forged) is not None


def _wait(pred, timeout_s=3.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return False


def _drain(bus):
    out = []
    while (ev := bus.recv(0.0)) is not None:
        out.append(ev)
    return out


def test_router_refuses_outsiders_and_holds_uavs_to_their_keys(creds):
    k = Keys(RUN)
    s = creds[auth.SCHED_USER]
    router = open_bus(BusConfig("router", listen=("tcp/127.0.0.1:0",), adminspace=True,
                                **auth.bus_fields(s, "scheduler")), attempts=3)
    try:
        loc = router.locators()
        assert loc, "the scheduler's router reads its own admin space"
        # outsiders: no credentials, a wrong password, a real user with another's password
        for up in (None, {"user": "uav-3", "password": "wrong"},
                   {"user": "uav-3", "password": creds[4].password}):
            with pytest.raises(BusError):
                open_bus(BusConfig("client", connect=tuple(loc), usrpwd=json.dumps(up) if up else None),
                         attempts=2, retry_s=0.01)
        router.subscribe(k.radio_all)
        router.subscribe(k.uav_ctrl_all)
        router.subscribe(k.sched_cmd)
        router.subscribe_liveliness(k.alive_all)
        router.declare_queryable(k.sched_register)
        u3 = open_bus(BusConfig("client", connect=tuple(loc), **auth.bus_fields(creds[3])), attempts=10)
        u5 = open_bus(BusConfig("client", connect=tuple(loc), **auth.bus_fields(creds[5])), attempts=10)
        try:
            u5.subscribe(k.radio_all)
            u5.subscribe(k.sched_cmd)
            time.sleep(0.3)
            for rnd in range(2):          # twice: a publisher's later puts as well as its first
                u3.put(k.radio(4, "state"), b"forged %d" % rnd)
                u3.put(k.sched_cmd, b"stop %d" % rnd)
                u3.put(k.uav_ctrl(4, "report"), b"not mine %d" % rnd)
                u3.put(k.radio(3, "state"), b"mine %d" % rnd)
                u3.put(k.uav_ctrl(3, "report"), b"my report %d" % rnd)
            u3.declare_token(k.alive(4))     # a fake token for another UAV
            u3.declare_token(k.alive(3))
            u3.declare_queryable(k.sched_register)
            assert _wait(lambda: sum(1 for e in router.inbox.pending() if e.kind == "sample") >= 4)
            assert _wait(lambda: u5.inbox.qsize() >= 2)
            time.sleep(0.3)
            at_sched = _drain(router)
            at_u5 = _drain(u5)
            assert sorted(e.key for e in at_sched if e.kind == "sample") == \
                sorted([k.radio(3, "state")] * 2 + [k.uav_ctrl(3, "report")] * 2)
            assert {e.key for e in at_sched if e.kind == "alive"} == {k.alive(3)}
            assert [e.key for e in at_u5] == [k.radio(3, "state")] * 2
            # the admin space and a fake register queryable: nothing answers the UAV / the scheduler
            # (a session answers queries on its own admin space locally; the router's stays closed)
            admin = [str(r.ok.key_expr) for r in u3.session.get("@/**", timeout=1.0) if r.ok is not None]
            assert not [x for x in admin if not x.startswith(f"@/{u3.zid()}/")], admin
            assert [r for r in u3.session.get(f"@/{router.zid()}/**", timeout=1.0) if r.ok is not None] == []
            assert router.query(k.sched_register, b"?", timeout_s=0.5) == []
            # an unsigned sample (a raw session put, without the run key's tag) is dropped and counted
            u3.session.put(k.radio(3, "state"), b"unsigned")
            u3.put(k.radio(3, "state"), b"signed")
            assert _wait(lambda: u5.inbox.qsize() >= 1)
            time.sleep(0.2)
            assert [e.payload for e in _drain(u5)] == [b"signed"] and u5.unauthenticated == 1
        finally:
            u3.close()
            u5.close()
    finally:
        router.close()


# ------------------------------------------------------ scheduler and agent, unit level
class _FakeQuery:
    def __init__(self):
        self.replies = []

    def __enter__(self):
        return self

    def __exit__(self, *a):
        return None

    def reply(self, key, payload, attachment=None):
        self.replies.append(msgpack.unpackb(payload))


class _ReplyBus:
    """The scheduler's replies go to the query's own ``reply`` (no session)."""

    def reply(self, ev, key, payload):
        ev.query.reply(key, payload)


def _scheduler(tmp_path, creds):
    from uavrel.runtime.scheduler import Scheduler
    from uavrel.scenario import load_scenario
    from uavrel.trace import TraceWriter

    sc = load_scenario(ROOT / "scenarios" / "synthetic-quickstart.yaml")
    (tmp_path / "s").mkdir()
    run = auth.generate(tmp_path / "s", RUN, sc.n_uavs)
    s = Scheduler(sc, Keys(RUN), _ReplyBus(), TraceWriter(tmp_path / "sched.jsonl"))
    s.creds = auth.load(run / "sched.json")
    return s, {i: auth.load(run / auth.cred_name(i)) for i in (3, 4)}


def _ask(s, op, uav, key=None, pid=1234, nonce=None, as_uav=None):
    nonce = nonce or secrets.token_bytes(16)
    m = {"op": op, "uav": uav, "pid": pid, "host": "h"}
    if key is not None:
        m.update(nonce=nonce, proof=auth.register_proof(key, RUN, as_uav or uav, op, pid, nonce))
    q = _FakeQuery()
    s._on_query(Event("query", Keys(RUN).sched_register, msgpack.packb(m), query=q))
    return q.replies[-1]


def test_scheduler_registers_a_uav_only_with_its_own_key(tmp_path, creds):
    s, u = _scheduler(tmp_path, creds)
    assert not _ask(s, "register", 3)["ok"]                              # no proof
    assert not _ask(s, "register", 3, key=u[4].uav_key, as_uav=3)["ok"]  # UAV 4 posing as 3
    nonce = secrets.token_bytes(16)
    assert _ask(s, "register", 3, key=u[3].uav_key, nonce=nonce)["ok"]
    assert not _ask(s, "register", 3, key=u[3].uav_key, nonce=nonce)["ok"]   # a replay
    assert not _ask(s, "ready", 3)["ok"] and _ask(s, "ready", 3, key=u[3].uav_key)["ok"]
    assert s.registered.keys() == {3} and s.ready == {3} and s.counts["bad_proof"] == 4


def _envelope(src, seq=1, phase=1):
    pose = Pose(np.eye(3), np.array([1.0, 2.0, 3.0]))
    return encode(Envelope(StateRefresh(src, 1, pose), seq, phase, 0, 0, 0))


def test_scheduler_ignores_an_envelope_claiming_another_source(tmp_path, creds):
    s, _ = _scheduler(tmp_path, creds)
    k = Keys(RUN)
    s._on_radio(Event("sample", k.radio(3, "state"), _envelope(src=4)))
    assert s.counts["radio_spoofed"] == 1 and s.counts["collisions"] == 0 and s.coll == []


def test_uav_drops_an_envelope_whose_source_is_not_its_key(tmp_path):
    from uavrel.runtime.agent import AgentOptions, UavAgent
    from uavrel.trace import TraceWriter

    a = UavAgent(AgentOptions(2, RUN), None, TraceWriter(tmp_path / "uav-002.jsonl"))
    try:
        a._on_radio(Event("sample", Keys(RUN).radio(3, "state"), _envelope(src=4)))
        assert a.drops["spoofed"] == 1
        assert not any(a.future.values()) and a.cur is None
    finally:
        a.close()
