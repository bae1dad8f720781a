"""What a node's parts share (schemes/nodestate.py): the neighbourhood's bookkeeping."""

from __future__ import annotations

import numpy as np

from uavrel.graph.measurements import CommonView, Detection, Range
from uavrel.lie import Pose
from uavrel.scenario import parse_scenario
from uavrel.schemes.messages import TRUST_FRAME, TRUST_FULL, TRUST_NONE, TRUST_POSITION, InitCmd, StateRefresh
from uavrel.schemes.nodestate import Neighbourhood, member_trust
from uavrel.sensors.suite import camera_of

CAM = camera_of(parse_scenario({"n_uavs": 2}))


def _at(x: float) -> Pose:
    return Pose(np.eye(3), np.array([x, 0.0, 0.0]))


def _init(j: int, layer: int, trust: int = TRUST_FULL, ranges=(), dets=()) -> InitCmd:
    return InitCmd(j, _at(10.0 * j), layer, tuple(ranges), tuple(dets), None, trust)


def test_member_trust_follows_the_members_setting() -> None:
    assert member_trust(TRUST_FULL, "full") and member_trust(TRUST_FULL, "position")
    assert member_trust(TRUST_POSITION, "position") and not member_trust(TRUST_POSITION, "full")
    assert not any(member_trust(t, "position") for t in (TRUST_NONE, TRUST_FRAME, None))


def test_measurements_are_known_once_and_ranges_read_either_way() -> None:
    r12, r23 = Range(1, 2, 50.0, 0.1), Range(2, 3, 30.0, 0.1)
    det = Detection(2, 3, (100.0, 200.0), 1.0)
    nb = Neighbourhood(2, [r12], [det], None, CAM, lambda *a: None)
    assert nb.ranges == {1: r12} and nb.my_detections == {3: det}
    nb.add(r12)
    nb.add(r23)
    nb.add(r23)
    nb.add(Detection(2, 3, (1.0, 2.0), 1.0))         # same key (d, 2, 3): already known
    e = CommonView(2, 3, np.eye(3), np.array([1.0, 0.0, 0.0]), 30.0, 0.01, 0.01, 0.1, 50)
    nb.add(e)
    nb.add(e)
    assert nb.known.ranges == [r12, r23] and nb.known.detections == [det] and nb.known.common_views == [e]
    assert nb.range_between(3, 2) == nb.range_between(2, 3) == 30.0 and nb.range_between(1, 3) is None


def test_hearing_an_init_cmd_records_its_sender_and_measurements() -> None:
    seen: list[tuple] = []
    nb = Neighbourhood(2, [Range(1, 2, 10.0, 0.1)], [], None, CAM, lambda *a: seen.append(a))
    r13 = Range(1, 3, 20.0, 0.1)
    nb.hear(_init(1, 1, ranges=[Range(1, 2, 10.0, 0.1), r13]))
    nb.hear(_init(4, 2, TRUST_POSITION))
    assert nb.heard_order == [1, 4] and nb.states[1].t[0] == 10.0 and nb.rot_untrusted == {4}
    assert nb.known.ranges == [Range(1, 2, 10.0, 0.1), r13]
    assert nb.knows(1) and nb.knows(2) and not nb.knows(3)
    nb.verify_view(1, None)
    assert seen == [(2, None, 1, None, 10.0)]          # the view is verified with the known range
    nb.refresh(StateRefresh(1, 1, _at(11.0)))
    nb.refresh(StateRefresh(7, 1, _at(70.0)))          # never heard: ignored
    assert {j: p.t[0] for j, p in nb.states.items()} == {1: 11.0, 4: 40.0}


def test_guesses_are_counted_but_not_anchors_nor_members() -> None:
    nb = Neighbourhood(5, [], [], None, CAM, lambda *a: None, members="full")
    nb.hear(_init(1, 1))
    nb.hear(_init(3, 2, TRUST_POSITION))
    nb.guesses[4] = _init(4, 2, TRUST_NONE)
    assert nb.knows(4) and set(nb.anchors()) == {1, 3}
    assert nb.members_heard() == {1} and not nb.is_member(3) and not nb.is_member(4)
    assert nb.announced_layers() == {1: 1, 3: 2, 4: 2}      # the BFS tree counts every Init_cmd
