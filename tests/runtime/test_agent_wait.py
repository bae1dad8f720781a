"""How long an agent waits for a radio message the scheduler heard (uavrel/runtime/agent.py
``UavAgent._owed``): a late delivery never changes what the node absorbs; only a sender the
scheduler dropped stops being waited for, ``missing_wait_s`` after the close."""

from __future__ import annotations

import numpy as np
import pytest

from fake_bus import FakeBus
from uavrel.lie import Pose
from uavrel.net import ctrl
from uavrel.net.bus import Event
from uavrel.net.codec import Envelope, encode
from uavrel.net.link import LinkModel
from uavrel.runtime.agent import AgentOptions, UavAgent, _PhaseState
from uavrel.schemes.messages import StateRefresh
from uavrel.schemes.schedule import Phase, PhaseReport
from uavrel.trace import TraceWriter, read_trace

RUN = "wait-1-abcdef"


class FakeNode:
    """Records what each phase delivered to it."""

    pose = None

    def __init__(self) -> None:
        self.inboxes: list[list] = []

    def end_phase(self, phase: Phase, inbox: list) -> PhaseReport:
        self.inboxes.append(list(inbox))
        return PhaseReport(uav=3, phase=phase.index, begin_s=0.0, end_s=0.0, sent_bytes=0, initialised=True,
                           pending_init=False, layer=1, stopped=False, iteration=1, cost=None)


@pytest.fixture
def setup(tmp_path, quickstart):
    now = [0.0]
    a = UavAgent(AgentOptions(3, RUN, missing_wait_s=5.0), FakeBus(), TraceWriter(tmp_path / "uav-003.jsonl"),
                 clock=lambda: now[0])
    a.node = FakeNode()
    net = quickstart.network
    assert net.loss == 0.0
    a.link = LinkModel(net, quickstart.seed, {3: np.zeros(3), 4: np.array([1.0, 0, 0]), 5: np.array([2.0, 0, 0])})
    a.cur = _PhaseState(Phase(1, "iterate", (4, 5), {4: 0, 5: 1}), 0.0)
    a.last_phase = 1
    yield a, now, tmp_path / "uav-003.jsonl"
    a.close()


def _radio(a: UavAgent, src: int, slot: int) -> Event:
    pose = Pose(np.eye(3), np.array([float(src), 0.0, 0.0]))
    return Event("sample", a.keys.radio(src, "state"), encode(Envelope(StateRefresh(src, 1, pose), 1, 1, slot, 0, 0)))


def _close(a: UavAgent) -> Event:
    return Event("sample", a.keys.sched_cmd, ctrl.pack("close", i=1, sent={4: 1, 5: 1}, coll=[]))


def _reports(a: UavAgent) -> int:
    return sum(1 for k, _ in a.bus.puts if k == a.keys.uav_ctrl(3, "report"))


def test_a_message_from_a_live_sender_is_waited_for_however_late(setup) -> None:
    a, now, trace = setup
    assert a.handle(_radio(a, 4, 0)) is None
    assert a.handle(_close(a)) is None
    now[0] = 600.0                                   # far past missing_wait_s: still owed
    assert a.poll() is None
    assert a.cur is not None and _reports(a) == 0 and a.drops["transport"] == 0
    assert a.handle(_radio(a, 5, 1)) is None         # it arrives: the phase ends with both messages
    assert a.cur is None and _reports(a) == 1
    assert [m.src for m in a.node.inboxes[0]] == [4, 5]
    assert not [r for r in read_trace(trace) if r["ev"] == "drop"]


def test_a_dropped_senders_message_is_waited_for_missing_wait_s_then_traced(setup) -> None:
    a, now, trace = setup
    a.handle(_radio(a, 4, 0))
    a.handle(Event("sample", a.keys.sched_cmd, ctrl.pack("drop", uav=5, cause="died")))
    a.handle(_close(a))
    now[0] = 4.0
    assert a.poll() is None and a.cur is not None    # within missing_wait_s of the close
    now[0] = 5.5
    assert a.poll() is None and a.cur is None and _reports(a) == 1
    assert [m.src for m in a.node.inboxes[0]] == [4]
    assert a.drops["transport"] == 1
    assert [(r["cause"], r["src"]) for r in read_trace(trace) if r["ev"] == "drop"] == [("transport", 5)]
