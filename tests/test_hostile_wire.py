"""A hostile peer's packets against the scheduler's and the agents' dispatch (issue 15, item 2).

Each test replays one finding of issue 15 ("one packet crashes processes", replays) against the
pure handlers, with a fake bus in place of Zenoh: the process survives, the packet is counted by
cause and dropped, and the genuine traffic is unharmed. The end-to-end test injects the worst of
them into a running quickstart swarm through a second Zenoh session.
"""

from __future__ import annotations

import json
import tracemalloc
import zlib
from pathlib import Path

import msgpack
import numpy as np
import pytest

from fake_bus import FakeBus
from uavrel.net import ctrl
from uavrel.lie import Pose, R_from_ypr
from uavrel.net.codec import CodecError, Envelope, decode, encode
from uavrel.net.keys import Keys
from uavrel.net.link import LinkModel
from uavrel.net.bus import Event
from uavrel.runtime.agent import AgentOptions, UavAgent, _PhaseState
from uavrel.runtime.scheduler import Scheduler
from uavrel.schemes.messages import InitCmd, StateRefresh
from uavrel.schemes.schedule import Phase
from uavrel.trace import TraceWriter, read_trace
from uavrel.vision.codec import _HDR

RUN = "hostile-1-abcdef"
INF = float("inf")


class FakeQuery:
    def __init__(self) -> None:
        self.replies: list[bytes] = []

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None

    def reply(self, _key: str, payload: bytes, attachment: bytes | None = None) -> None:
        self.replies.append(payload)


def _pose() -> Pose:
    return Pose(R_from_ypr(0.1, 0.0, 0.0), np.array([1.0, 2.0, 30.0]))


@pytest.fixture
def agent(tmp_path):
    a = UavAgent(AgentOptions(3, RUN), FakeBus(), TraceWriter(tmp_path / "trace" / "uav-003.jsonl"))
    yield a
    a.close()


@pytest.fixture
def sched(tmp_path, quickstart):
    tw = TraceWriter(tmp_path / "trace" / "scheduler.jsonl")
    s = Scheduler(quickstart, Keys(RUN), FakeBus(), tw)
    yield s
    tw.close()


def _cmd(op: str, **f) -> Event:
    return Event("sample", Keys(RUN).sched_cmd, ctrl.pack(op, **f))


def _drops(tmp_path: Path, who: str) -> list[dict]:
    return [e for e in read_trace(tmp_path / "trace" / f"{who}.jsonl") if e["ev"] == "drop"]


# ------------------------------------------------------------------ agents
@pytest.mark.parametrize("fields", [
    {"op": "phase", "i": INF, "kind": "iterate", "active": [1], "slots": {1: 0}, "vms": 0.0},
    {"op": "phase", "i": 1, "kind": "iterate", "active": 5, "slots": {1: 0}, "vms": 0.0},
    {"op": "phase", "i": 1, "kind": ["x"], "active": [1], "slots": {}, "vms": 0.0},
    {"op": "phase", "i": 1, "kind": "iterate", "active": [1], "slots": {1: 0}, "vms": float("nan")},
    {"op": "grant", "i": INF, "slot": 0},
    {"op": "close", "i": 1, "sent": {"a": b"x"}, "coll": 3},
    {"op": "stop", "reason": b"\xff"},
    {"op": "drop", "uav": INF},
    {"op": "zzz", "i": b"x"},
])
def test_agent_survives_malformed_commands(agent, tmp_path, fields) -> None:
    """Issue 15: ``{"op": "phase", "i": inf}`` killed all 10 agents (OverflowError)."""
    ev = Event("sample", agent.keys.sched_cmd, msgpack.packb(fields, use_bin_type=True))
    assert agent._dispatch(ev) is None
    assert agent.drops["ctrl_malformed"] == 1 and agent.last_phase == 0 and agent.cur is None
    assert [d["cause"] for d in _drops(tmp_path, "uav-003")] == ["ctrl_malformed"]


def test_agent_refuses_a_phase_that_jumps(agent, tmp_path) -> None:
    """Issue 15: ``phase i = 1e9`` stalled a run 130 s; only the next index is accepted."""
    ev = _cmd("phase", **ctrl.phase_fields(Phase(10**9, "iterate", (1, 2), {1: 0, 2: 1}), 5.0))
    assert agent._dispatch(ev) is None
    assert agent.last_phase == 0 and agent.cur is None and agent.drops["ctrl_phase_jump"] == 1
    assert _drops(tmp_path, "uav-003")[0]["cause"] == "ctrl_phase_jump"


def test_agent_survives_garbage_radio_and_counts_it(agent, quickstart) -> None:
    k = agent.keys
    for payload in (b"\x00" * 100, msgpack.packb([[[[]]]] * 3)):
        assert agent._dispatch(Event("sample", k.radio(4, "init"), payload)) is None
    assert agent.drops["malformed"] == 2
    # a well-formed header around a malformed body is filed like any message (its body is decoded
    # only if the link model delivers it) and dropped as malformed when it is judged
    body = {"v": 1, "type": "init", "src": 4, "seq": 1, "phase": 1, "slot": 0, "tv_ns": 0, "tw_ns": 0,
            "body": {"x": [0, 0, 0, 0, 0, 0, 1], "L": 1, "d": 5}}
    agent.cur = st = _PhaseState(Phase(1, "iterate", (4,), {4: 0}), 0.0)
    agent.last_phase = 1
    assert agent._dispatch(Event("sample", k.radio(4, "init"), msgpack.packb(body))) is None
    assert len(st.rx[4]) == 1 and agent.drops["malformed"] == 2
    agent.link = LinkModel(quickstart.network, quickstart.seed, {3: np.zeros(3), 4: np.array([1.0, 0.0, 0.0])})
    st.close = {"sent": {4: 1}, "coll": set()}
    assert agent._judge(st, st.rx[4][0]) is None
    assert agent.drops["malformed"] == 3


def test_agent_keeps_the_first_copy_of_a_replayed_envelope(agent) -> None:
    agent.cur = _PhaseState(Phase(1, "iterate", (4,), {4: 0}), 0.0)
    agent.last_phase = 1
    data = encode(Envelope(StateRefresh(4, 1, _pose()), 7, 1, 0, 0, 0))
    key = agent.keys.radio(4, "state")
    for _ in range(3):
        agent._dispatch(Event("sample", key, data))
    assert len(agent.cur.rx[4]) == 1 and agent.drops["duplicate"] == 2


# ------------------------------------------------------------------ codec
def test_init_with_an_integer_where_a_list_goes_is_malformed() -> None:
    """Issue 15: such an init body killed 9 agents (TypeError in the codec)."""
    env = msgpack.unpackb(encode(Envelope(InitCmd(4, _pose(), 1, (), (), None), 1, 1, 0, 0, 0)), raw=False)
    for key in ("d", "u", "X"):
        env["body"][key] = 5
        with pytest.raises(CodecError):
            decode(msgpack.packb(env, use_bin_type=True))
        del env["body"][key]


def test_compression_bomb_is_refused_without_inflating_it() -> None:
    """Issue 15: a 389 kB Init_cmd carrying a compression bomb raised each agent to 904 MB."""
    c = zlib.compressobj(9)
    chunk = bytes(1 << 20)
    kp = b"".join(c.compress(chunk) for _ in range(400)) + c.flush()    # 400 MB of keypoint block
    blob = _HDR.pack(b"F2", 0, 10, len(kp)) + kp + bytes(320)
    env = msgpack.unpackb(encode(Envelope(InitCmd(4, _pose(), 1, (), (), None), 1, 1, 0, 0, 0)), raw=False)
    env["body"]["z"] = blob
    data = msgpack.packb(env, use_bin_type=True)
    assert len(data) < 1 << 20
    tracemalloc.start()
    try:
        with pytest.raises(CodecError, match="cap"):
            decode(data)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 << 20, peak


# ------------------------------------------------------------------ scheduler
def test_scheduler_survives_malformed_uav_messages(sched, tmp_path) -> None:
    """Issue 15: ``begun`` with i = inf and a report with a string end_s killed the scheduler."""
    k = sched.keys
    sched.phase = Phase(1, "lti", (3,), {3: 0})
    sched._dispatch(Event("sample", k.uav_ctrl(3, "begun"), ctrl.pack("begun", uav=3, i=INF, send=True)))
    r = ctrl.report_fields(__import__("uavrel.schemes.schedule", fromlist=["PhaseReport"]).PhaseReport(
        3, 1, 0.0, 0.0, 0, True, False, 1, False, 0, None))
    r["r"][3] = "0.5"                                      # end_s as a string
    sched._dispatch(Event("sample", k.uav_ctrl(3, "report"), ctrl.pack("report", uav=3, i=1, **r)))
    sched._dispatch(Event("sample", k.uav_ctrl(3, "report"), b"\xc1garbage"))
    assert sched.begun == {} and sched.reports == {}
    assert sched.counts["bad_ctrl"] == 3
    assert [d["cause"] for d in _drops(tmp_path, "scheduler")] == ["bad_ctrl"] * 3


def test_scheduler_survives_a_register_query_with_a_bytes_pid(sched) -> None:
    """Issue 15: a register query with a bytes pid killed the scheduler (its trace could not hold it)."""
    q = FakeQuery()
    ev = Event("query", sched.keys.sched_register, ctrl.pack("register", uav=3, pid=b"\x00", host="h"), query=q)
    sched._dispatch(ev)
    assert sched.counts["bad_query"] == 1 and 3 not in sched.registered
    assert ctrl.unpack(q.replies[0])["ok"] is False


def test_a_replayed_envelope_is_a_duplicate_not_a_collision(sched) -> None:
    """Issue 15: replaying a message in its phase made the scheduler mark a collision, so every
    receiver dropped the genuine one. A byte-identical repeat is now counted and ignored; a
    different message from the same sender in the phase is still a collision."""
    sched.phase, sched.open_slot = Phase(2, "iterate", (4,), {4: 0}), 0
    sched.begun = {4: ctrl.Begun(4, 2, True, 100, 7)}
    key = sched.keys.radio(4, "state")
    genuine = encode(Envelope(StateRefresh(4, 1, _pose()), 7, 2, 0, 0, 0))
    for _ in range(3):
        sched._dispatch(Event("sample", key, genuine))
    assert sched.heard == {4: 7} and sched.coll == [] and sched.counts["radio_duplicate"] == 2
    other = encode(Envelope(StateRefresh(4, 2, _pose()), 7, 2, 0, 0, 0))
    sched._dispatch(Event("sample", key, other))
    assert sched.coll == [(4, 7)] and sched.counts["collisions"] == 1


# ------------------------------------------------------------------ end to end
def _injector(run: Path):
    """A second Zenoh session on the run's router; with UAV 3's credentials when the run has them
    (uavrel.net.auth: a compromised UAV), whose puts on the scheduler's key the ACL may then refuse."""
    from uavrel.net.zenoh_bus import BusConfig, open_bus
    loc = json.loads((run / "sched.json").read_text())
    extra = {}
    if (run / "auth").exists():
        from uavrel.net import auth
        extra = auth.bus_fields(auth.find(run, 3), "client")
    return loc["run_id"], open_bus(BusConfig("client", connect=tuple(loc["locators"][:1]), **extra), attempts=20)


def test_injected_phase_inf_leaves_every_agent_alive(tmp_path) -> None:
    """Issue 15's worst packet, end to end: ``{"op": "phase", "i": inf}`` (and a phase jump) on
    the scheduler's command key of a running quickstart swarm; every agent survives and the run
    ends normally."""
    import time

    from tests.swarm_helpers import QUICKSTART, finish, kill_run, start, summary
    run = tmp_path / "run"
    p = start(["swarm", "up", str(QUICKSTART), "--out", str(run), "-q"])
    bus = None
    try:
        deadline = time.monotonic() + 60
        while not (run / "sched.json").exists() or not any(
                e.get("ev") == "all_ready" for e in (read_trace(run / "trace" / "scheduler.jsonl")
                                                     if (run / "trace" / "scheduler.jsonl").exists() else [])):
            assert time.monotonic() < deadline and p.poll() is None, "the swarm did not come up"
            time.sleep(0.05)
        run_id, bus = _injector(run)
        k = Keys(run_id)
        for payload in (msgpack.packb({"op": "phase", "i": INF}),
                        ctrl.pack("phase", **ctrl.phase_fields(Phase(10**9, "iterate", (1,), {1: 0}), 0.0)),
                        msgpack.packb({"op": "begun", "uav": 3, "i": INF})):
            bus.put(k.sched_cmd, payload)
            bus.put(k.uav_ctrl(3, "begun"), payload)
        r = finish(p, 180, run)
    finally:
        if bus is not None:
            bus.close()
        kill_run(p, run)
    assert r.returncode == 0, r.stdout + r.stderr
    procs = json.loads((run / "processes.json").read_text())
    assert set(procs["returncodes"].values()) == {0}, procs["returncodes"]     # every agent exited 0
    s = summary(run)
    assert s["converged"] and not s["swarm"]["dead"]
    if not (run / "auth").exists():      # without an ACL the packets reached every agent
        assert s["drops"].get("ctrl_malformed", 0) >= 10 and s["drops"].get("ctrl_phase_jump", 0) >= 10
