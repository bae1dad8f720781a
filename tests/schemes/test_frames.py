"""LTI frames (schemes/frames.py, ``estimation.lti_frames``): held frame members, rotations learnt
and told, and a frame fixed end to end on hand-built nodes."""

from __future__ import annotations

import numpy as np

from uavrel.graph.measurements import CommonView, Detection, Range
from uavrel.lie import Pose, R_from_ypr, geodesic_deg
from uavrel.scenario import parse_scenario
from uavrel.schemes.frames import Frames
from uavrel.schemes.lti import InitContext, rotate_about
from uavrel.schemes.messages import TRUST_FRAME, TRUST_FULL, FrameFix, InitCmd
from uavrel.schemes.node import Node
from uavrel.schemes.nodestate import Estimate, Neighbourhood, NodeConfig
from uavrel.schemes.schedule import Phase
from uavrel.sensors.suite import camera_of

CAM = camera_of(parse_scenario({"n_uavs": 2}))


class _Owner:
    """A stand-in for the placement a :class:`Frames` belongs to: records what it absorbs."""

    def __init__(self, uav: int) -> None:
        self.uav, self.trust, self.init_method, self.init_sent = uav, TRUST_FULL, "common_view", False
        self.absorbed: list[InitCmd] = []

    @property
    def member(self) -> bool:
        return self.trust == TRUST_FULL

    def absorb(self, msg: InitCmd) -> None:
        self.absorbed.append(msg)

    def context(self) -> InitContext:
        raise AssertionError("not needed here")

    def refine(self, pose: Pose) -> Pose:
        return pose


def _frames(uav: int = 5) -> tuple[Frames, _Owner, Neighbourhood, Estimate]:
    owner = _Owner(uav)
    nbhd = Neighbourhood(uav, [], [], None, CAM, lambda *a: None)
    est = Estimate(Pose.identity(), stopped=False)
    return Frames(owner, nbhd, est, NodeConfig(lti_frames=True)), owner, nbhd, est


def _member(j: int, root: int, pivot: tuple[float, float, float]) -> InitCmd:
    return InitCmd(j, Pose(np.eye(3), np.array([30.0, 0.0, 0.0])), 3, (), (), None, TRUST_FRAME, (root, *pivot))


def test_a_frame_member_is_held_as_a_guess_until_its_rotation_is_learnt() -> None:
    fr, owner, nbhd, _ = _frames()
    m = _member(7, 4, (10.0, 0.0, 0.0))
    assert fr.hold(m) and fr.holding and 7 in nbhd.guesses and fr.holds_view(7)
    fr.learn([(4, np.pi / 2)])
    assert fr.fixes == {4: np.pi / 2} and not fr.held and 7 not in nbhd.guesses
    (got,) = owner.absorbed
    assert got.trust == TRUST_FULL and got.frame is None
    assert np.allclose(got.pose.t, [10.0, 20.0, 0.0])            # turned about the pivot
    assert not fr.hold(_member(8, 4, (10.0, 0.0, 0.0)))           # its frame is known: not held
    assert np.allclose(fr.fixed(_member(8, 4, (10.0, 0.0, 0.0))).pose.t, [10.0, 20.0, 0.0])
    fr.learn([(4, 0.0)])                                          # the first rotation learnt wins
    assert fr.fixes == {4: np.pi / 2}


def test_rotations_are_told_once_after_the_init_cmd() -> None:
    fr, owner, _, _ = _frames()
    fr.learn([(4, 0.5)])
    frame, fixes = fr.announce()               # carried by the Init_cmd: nothing left to tell
    owner.init_sent = True
    assert frame is None and fixes == ((4, 0.5),) and not fr.pending
    fr.learn([(9, -0.25)])
    assert fr.pending
    fix = fr.tell()
    assert isinstance(fix, FrameFix) and fix.src == 5 and fix.fixes == ((4, 0.5), (9, -0.25)) and not fr.pending


def test_an_owner_in_a_frame_turns_itself_into_place() -> None:
    fr, owner, _, est = _frames()
    est.pose, est.stopped = Pose(np.eye(3), np.array([20.0, 0.0, 0.0])), True
    fr.own, owner.trust, owner.init_method = (3, np.zeros(3)), TRUST_FRAME, "common_view-in-frame"
    assert fr.announce()[0] == (3, 0.0, 0.0, 0.0)
    fr.learn([(3, np.pi)])
    assert fr.own is None and owner.trust == TRUST_FULL and owner.init_method == "common_view-in-frame>fixed"
    assert np.allclose(est.pose.t, [-20.0, 0.0, 0.0]) and not est.stopped


def test_a_frame_forced_on_one_anchor_is_fixed_by_a_descendant_and_told_back() -> None:
    """UAV 2 sees only UAV 1: LTI (lti_frames) roots a frame there instead of guessing. UAV 3 joins
    the frame by a common view with 2, and its detection of the placed UAV 4 fixes the frame's
    rotation; its Init_cmd carries the rotation, and UAV 2 turns itself into place on hearing it."""
    s = parse_scenario({"n_uavs": 4, "sensors": {"camera": {"fx": 300, "fy": 300, "pitch_down_deg": 0}}})
    cam = camera_of(s)
    T = {1: Pose.identity(), 2: Pose(R_from_ypr(0.2, 0, 0), np.array([-60.0, 10.0, 0.0])),
         3: Pose(R_from_ypr(0.1, 0, 0), np.array([20.0, -30.0, 0.0])),
         4: Pose(R_from_ypr(0.0, 0, 0), np.array([80.0, -40.0, 0.0]))}

    def rng(a: int, b: int) -> Range:
        return Range(min(a, b), max(a, b), float(np.linalg.norm(T[a].t - T[b].t)), 0.1)

    def det(a: int, b: int) -> Detection:
        uv = cam.project(cam.world_to_camera(T[a], T[b].t))[0]
        return Detection(a, b, (float(uv[0]), float(uv[1])), 1.0)

    d23 = rng(2, 3).d_m
    e23 = CommonView(2, 3, T[2].R.T @ T[3].R, T[2].R.T @ (T[3].t - T[2].t) / d23, d23, 0.002, 0.002, 0.1, 200)
    cv = lambda i, fi, j, fj, d: e23 if {i, j} == {2, 3} else None  # noqa: E731
    cfg = NodeConfig(detection_range_m=0.0, lti_frames=True)
    n2 = Node(2, [rng(1, 2), rng(2, 3)], [det(2, 1)], None, cam, cfg, cv)
    n2.end_phase(Phase(1, "lti", (1,), {1: 0}), [InitCmd(1, T[1], 1, (rng(1, 2),), (), None)])
    assert not n2.initialised                                # one anchor: it waits, as before
    n2.end_phase(Phase(2, "lti_force", (), {}), [])
    assert n2.trust == TRUST_FRAME and n2.guess and n2.init_method == "sees-frame-root"
    m2 = n2.begin_phase(Phase(3, "lti", (2,), {2: 0}))
    assert m2.trust == TRUST_FRAME and m2.frame[0] == 2 and np.allclose(m2.frame[1:], T[1].t)

    n3 = Node(3, [rng(2, 3), rng(3, 4)], [det(3, 4)], None, cam, cfg, cv)
    m4 = InitCmd(4, T[4], 2, (rng(3, 4),), (), None)
    n3.end_phase(Phase(3, "lti", (2, 4), {2: 0, 4: 1}), [m2, m4])
    assert n3.trust == TRUST_FULL and n3.init_method == "common_view-frame-fix"
    assert np.linalg.norm(n3.pose.t - T[3].t) < 0.5 and geodesic_deg(n3.pose.R, T[3].R) < 1.0
    fixed2 = rotate_about(m2.pose, T[1].t, n3.placement.frames.fixes[2])
    assert np.linalg.norm(fixed2.t - T[2].t) < 0.5 and geodesic_deg(fixed2.R, T[2].R) < 1.0
    assert n3.neighbourhood.is_member(2)                                     # held frame member turned into an anchor
    m3 = n3.begin_phase(Phase(4, "lti", (3,), {3: 0}))
    assert m3.trust == TRUST_FULL and dict(m3.fixes) == {2: n3.placement.frames.fixes[2]}

    n2.end_phase(Phase(4, "lti", (3,), {3: 0}), [m3])
    assert n2.trust == TRUST_FULL and not n2.guess and n2.init_method == "sees-frame-root>fixed"
    assert np.linalg.norm(n2.pose.t - T[2].t) < 0.5 and geodesic_deg(n2.pose.R, T[2].R) < 1.0

    # UAV 2 learnt the rotation after its Init_cmd went out: it tells it once, in an lti_fix phase,
    # and a UAV that held its frame Init_cmd turns it into an anchor
    assert n2.pending_fix and not n3.pending_fix
    fx = n2.begin_phase(Phase(5, "lti_fix", (2,), {2: 0}))
    assert isinstance(fx, FrameFix) and dict(fx.fixes) == {2: n3.placement.frames.fixes[2]} and not n2.pending_fix
    T[5] = Pose(R_from_ypr(0.0, 0, 0), np.array([-100.0, 40.0, 0.0]))
    n5 = Node(5, [rng(2, 5)], [], None, cam, cfg, cv)
    n5.end_phase(Phase(3, "lti", (2,), {2: 0}), [m2])
    assert 2 not in n5.heard and not n5.initialised
    n5.end_phase(Phase(5, "lti_fix", (2,), {2: 0}), [fx])
    assert n5.neighbourhood.is_member(2) and np.linalg.norm(n5.heard[2].pose.t - T[2].t) < 0.5
