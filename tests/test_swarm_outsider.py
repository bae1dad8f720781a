"""An outsider and a compromised UAV against a live swarm (docs/RUNTIME.md, "Threat model").

A real ``uavrel swarm up scenarios/synthetic-quickstart.yaml --set n_uavs=6`` runs; its router's
locator comes from RUN/sched.json. While it runs, from this process (plain zenoh sessions, each
opened with a timeout and closed):

* sessions without credentials, with a wrong password, and with UAV 3's user but UAV 4's password
  cannot open a session to the router at all;
* a session holding UAV 3's real credentials (RUN/auth/uav-003.json) puts on UAV 4's radio and
  control keys and on the scheduler's command key, each put signed with the run key (so the
  run-key MAC would pass it: only the access control stands in the way), subscribes to the admin
  space and queries it; every forged payload carries a marker;
* an observer session with the tracker's listen-only credentials subscribes to the radio plane
  and the scheduler's commands: it sees the swarm's real traffic (whose MACs this test's signer
  reproduces, so the forged puts were signed right) and none of the forged payloads.

Nothing reaches the swarm: no trace holds a drop that a forged payload would cause, and the run
converges to the states and packet counts of a clean ``uavrel sim`` of the same scenario.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
import threading
import time
from pathlib import Path

import msgpack
import pytest
import zenoh

from swarm_helpers import SCENARIOS, finish, kill_run, sched_events, start, state_gap, summary, uavrel, wait_json

SCENARIO = SCENARIOS / "synthetic-quickstart.yaml"
ARGS = ["--set", "n_uavs=6"]          # the smallest reduction that converges (5: no quorum)
#: drop causes a forged payload would leave in the agents' traces, and control-plane counts in the
#: scheduler's, had it been delivered
AGENT_CAUSES = {"malformed", "spoofed", "foreign_key", "unknown_src", "ctrl_malformed", "ctrl_phase_jump",
                "ctrl_old_phase", "ctrl_other_phase", "flood", "duplicate", "conflicting_copy", "bad_phase"}
SCHED_COUNTS = {"bad_ctrl", "bad_query", "radio_malformed", "radio_spoofed", "radio_duplicate", "internal_error",
                "collisions", "late_ctrl", "bad_proof"}


def _config(locator: str, usrpwd: dict | None) -> zenoh.Config:
    """A client of the run's router, as the runtime configures one (ZENOH.md: explicit endpoint,
    no multicast scouting, no shared memory); the open tries once (a refused one fails at once,
    not after retrying until a timeout)."""
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps("client"))
    c.insert_json5("connect/endpoints", json.dumps([locator]))
    c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("transport/shared_memory/enabled", "false")
    c.insert_json5("connect/timeout_ms", "0")
    if usrpwd is not None:
        c.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd))
    return c


def _open(locator: str, usrpwd: dict | None, timeout_s: float = 10.0) -> zenoh.Session:
    """``zenoh.open`` bounded by ``timeout_s`` (a hung open fails the test instead of hanging it);
    raises what the open raised."""
    box: dict = {}

    def run() -> None:
        try:
            box["s"] = zenoh.open(_config(locator, usrpwd))
        except Exception as exc:     # zenoh.ZError
            box["e"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout_s)
    assert not t.is_alive(), f"zenoh.open did not return within {timeout_s} s"
    if "e" in box:
        raise box["e"]
    return box["s"]


def _tag(run_key: bytes, key: str, payload: bytes) -> bytes:
    """The run-key MAC the runtime puts in every attachment (docs/RUNTIME.md, "run-key MAC"):
    HMAC-SHA256 over the key expression, a zero byte and the payload. The observer checks it on
    the swarm's own samples, so a change of the format fails this test instead of weakening it."""
    return hmac.new(run_key, key.encode() + b"\0" + payload, hashlib.sha256).digest()


def _creds(run: Path, name: str) -> dict:
    return json.loads((run / "auth" / name).read_text())


def _forgeries(base: str, marker: bytes) -> list[tuple[str, bytes]]:
    """UAV 3's attempts on keys that are not its own, each payload carrying ``marker``: garbage on
    UAV 4's radio keys (a receiver would trace it ``malformed``), a well-formed ``begun`` and a
    broken ``report`` as UAV 4 (the scheduler would act on the first, count the second ``bad_ctrl``),
    a ``stop`` and a garbage command on the scheduler's key (every agent would stop early / trace
    ``ctrl_malformed``)."""
    def pack(m: dict) -> bytes:
        return msgpack.packb(m, use_bin_type=True)

    return [
        (f"{base}/radio/4/state", b"forged radio " + marker),
        (f"{base}/radio/4/init", b"forged radio " + marker),
        (f"{base}/ctrl/uav/4/begun", pack({"op": "begun", "uav": 4, "i": 1, "send": False, "bytes": 0,
                                           "seq": None, "forged": marker})),
        (f"{base}/ctrl/uav/4/report", pack({"op": "report", "uav": 4, "i": 1, "forged": marker})),
        (f"{base}/ctrl/sched/cmd", pack({"op": "stop", "reason": "forged", "forged": marker})),
        (f"{base}/ctrl/sched/cmd", b"forged command " + marker),
    ]


def test_outsider_and_compromised_uav_cannot_reach_a_live_swarm(tmp_path):
    ref = tmp_path / "sim"                 # the clean reference first: no fork after zenoh.open
    r = uavrel(["sim", str(SCENARIO), "--out", str(ref), "-q", *ARGS])
    assert r.returncode == 0, r.stderr
    run = tmp_path / "swarm"
    launcher = start(["swarm", "up", str(SCENARIO), "--out", str(run), "-q", *ARGS])
    sessions: list[zenoh.Session] = []
    try:
        info = wait_json(run / "sched.json", 60, (launcher,))
        loc = next(x for x in info["locators"] if "127.0.0.1" in x)
        base = f"uavrel/{info['run_id']}"
        u3, u4, tracker = (_creds(run, n) for n in ("uav-003.json", "uav-004.json", "tracker.json"))
        run_key = bytes.fromhex(u3["run_key"])

        # (a) outsiders: no credentials, a wrong password, a real user with another UAV's password
        refused: list[int] = []
        for up in (None, {"user": u3["user"], "password": secrets.token_hex(24)},
                   {"user": u3["user"], "password": u4["password"]}):
            with pytest.raises(zenoh.ZError):
                sessions.append(_open(loc, up))
            refused.append(time.time_ns())

        # the observer: listen-only rights, sees what the router delivers on the radio plane and commands
        seen: list[tuple[str, bytes, bytes | None]] = []
        observer = _open(loc, {"user": tracker["user"], "password": tracker["password"]})
        sessions.append(observer)

        def on_sample(s: zenoh.Sample) -> None:
            seen.append((str(s.key_expr), s.payload.to_bytes(),
                         s.attachment.to_bytes() if s.attachment is not None else None))

        observer.declare_subscriber(f"{base}/radio/**", on_sample)
        observer.declare_subscriber(f"{base}/ctrl/sched/cmd", on_sample)

        # UAV 3's real credentials: the session opens (so the refusals above were the credentials')
        attacker = _open(loc, {"user": u3["user"], "password": u3["password"]})
        sessions.append(attacker)
        admin_seen: list[str] = []
        attacker.declare_subscriber("@/**", lambda s: admin_seen.append(str(s.key_expr)))

        # (b) UAV 3 on keys that are not its own, signed with the run key, from now until the run
        # stops (registration, every phase, the stop)
        attempts: list[int] = []
        deadline = time.monotonic() + 60
        while launcher.poll() is None and not any(e["ev"] == "stop" for e in sched_events(run)):
            assert time.monotonic() < deadline, "the swarm did not stop"
            marker = b"<forged-%d>" % len(attempts)
            for key, payload in _forgeries(base, marker):
                attacker.put(key, payload, attachment=_tag(run_key, key, payload),
                             congestion_control=zenoh.CongestionControl.BLOCK)
            attempts.append(time.time_ns())
            time.sleep(0.02)             # the attack's pace, not a synchronisation
        admin = [str(rep.ok.key_expr) for rep in attacker.get("@/**", timeout=1.0) if rep.ok is not None]
        router_admin = [rep for rep in attacker.get(f"@/{info_zid(run)}/**", timeout=1.0) if rep.ok is not None]
        own = str(attacker.zid())
        res = finish(launcher, 120, run)
    finally:
        for s in reversed(sessions):
            s.close()
        kill_run(launcher, run)
    assert res.returncode == 0, res.stdout + res.stderr

    sched = sched_events(run)
    t_ready = next(e["w_ns"] for e in sched if e["ev"] == "all_ready")
    t_stop = next(e["w_ns"] for e in sched if e["ev"] == "stop")
    during = sum(1 for t in attempts if t_ready <= t <= t_stop)
    assert during >= 3, (f"{during} rounds of forged puts while the swarm ran "
                         f"({len(attempts)} in all, {(t_stop - t_ready) / 1e6:.0f} ms of phases)")
    assert max(refused) < t_stop, "the refused sessions were tried after the router had stopped"
    # the observer saw the swarm's own traffic, with the MACs this test's signer makes ...
    radio = [x for x in seen if "/radio/" in x[0]]
    assert radio and any(k.endswith("/ctrl/sched/cmd") for k, _, _ in seen), "the observer saw no traffic"
    assert all(a == _tag(run_key, k, p) for k, p, a in seen), "a sample whose MAC this test does not reproduce"
    # ... and none of the forged payloads
    assert not [x for x in seen if b"forged" in x[1]], [x for x in seen if b"forged" in x[1]][:3]
    # the admin space: nothing from the router; only the attacker's own session answers (and
    # publishes its own transport events) locally
    assert [x for x in admin if not x.startswith(f"@/{own}/")] == [], (own, admin)
    assert router_admin == [], router_admin
    assert [x for x in admin_seen if not x.startswith(f"@/{own}/")] == [], (own, admin_seen)
    # nothing reached the swarm: no drop a forged payload causes, no such count at the scheduler
    evs = _agent_events(run)
    drops = [e for e in evs if e["ev"] == "drop" and e.get("cause") in AGENT_CAUSES]
    assert drops == [], drops[:5]
    s = summary(run)
    counts = s["swarm"]["ctrl_counts"]
    assert {k: v for k, v in counts.items() if k in SCHED_COUNTS and v} == {}, counts
    for op in ("begun", "report"):       # the scheduler took in exactly what the agents sent
        sent = sum(1 for e in evs if e["ev"] == "ctrl" and e.get("dir") == "tx" and e.get("op") == op)
        assert counts.get(f"rx_{op}") == sent > 0, (op, counts.get(f"rx_{op}"), sent)
    assert s["converged"] and s["swarm"]["dead"] == []
    a = summary(ref)
    dt, dr = state_gap(a, s)
    assert dt <= 1e-6 and dr <= 1e-6, (dt, dr)
    assert a["packets"] == s["packets"] and a["bytes"] == s["bytes"]
    print(f"3 outsider sessions refused; {during} rounds of {len(_forgeries(base, b''))} forged puts while the swarm "
          f"ran ({len(attempts)} in all); the observer saw {len(radio)} radio samples and "
          f"{len(seen) - len(radio)} scheduler commands, none forged; admin space: {len(admin)} replies, all from "
          f"the attacker's own session; states = sim within {dt:.1e} m / {dr:.1e} rad")


def info_zid(run: Path) -> str:
    """The scheduler router's Zenoh id, from its trace's first record."""
    return next(e["zid"] for e in sched_events(run) if e["ev"] == "sched_start")


def _agent_events(run: Path) -> list[dict]:
    """Every record of the agents' traces (a torn last line skipped)."""
    out = []
    for p in sorted((run / "trace").glob("uav-*.jsonl")):
        for line in p.read_text().splitlines():
            try:
                out.append(json.loads(line))
            except ValueError:
                continue
    return out
