"""Radio messages of the 2023 paper: Init_cmd (section IV-B) and StateRefresh_cmd (V-C).

Init_cmd carries the sender's state, its ranges, detections and (compressed) features;
we add the sender's layer (one small integer) so that a receiver learns its hop count
from UAV 1 without extra traffic, and a trust level: a node whose yaw LTI could not pin down
lets receivers use its position but not its rotation while they initialise (it still iterates,
estimation.members), and a node that
could only be placed by a last-resort guess still informs its neighbours once but is never
built upon (not an anchor, not in local graphs). StateRefresh_cmd carries the state and the
iteration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavrel.graph.measurements import Detection, Range
from uavrel.lie import Pose
from uavrel.sensors.frontend import Features

#: How far receivers may build on a sender's Init_cmd state.
TRUST_FULL = 0        # pose pinned by its measurements to trusted anchors
TRUST_POSITION = 1    # position pinned, yaw ambiguous: LTI anchors only its position; it iterates
TRUST_NONE = 2        # a last-resort guess: counted and heard, never built upon
#: placed in a LTI frame (schemes/frames.py): pose known up to one rotation about the vertical
#: through the frame's pivot; built upon only by receivers that know the frame's rotation (``fixes``)
TRUST_FRAME = 3
TRUST_LEVELS = (TRUST_FULL, TRUST_POSITION, TRUST_NONE, TRUST_FRAME)


@dataclass(frozen=True)
class InitCmd:
    src: int
    pose: Pose
    layer: int
    ranges: tuple[Range, ...]
    detections: tuple[Detection, ...]
    features: Features | None
    trust: int = 0           # one of TRUST_LEVELS (how LTI placed the sender)
    frame: tuple[int, float, float, float] | None = None   # TRUST_FRAME: (frame root, pivot x, y, z)
    fixes: tuple[tuple[int, float], ...] = ()   # frame rotations the sender knows: (frame root, rad)
    # UAV 1's own displacement since the last period (sensors.odometry), as UAV 1 measured it and
    # every Init_cmd relays it: what a carried UAV needs to move its estimate into UAV 1's new frame
    root_motion: Pose | None = None

    kind = "init"


@dataclass(frozen=True)
class StateRefresh:
    src: int
    iteration: int
    pose: Pose

    kind = "state"


@dataclass(frozen=True)
class CoarseUp:
    """Convergecast of the two-level correction (:mod:`uavrel.schemes.sync`): the sender's
    subtree sums, addressed to its parent in the BFS tree (every neighbour hears it; only the
    parent adds it). ``at_x`` / ``at_cand``: packed (cost[, g, H]) at the current states and
    the cost at the states moved by the pending candidate step; ``n`` / ``n_cand``: UAVs summed
    in each."""

    src: int
    cycle: int
    parent: int
    n: int
    at_x: tuple[float, ...]
    n_cand: int = 0
    at_cand: tuple[float, ...] | None = None

    kind = "cup"


@dataclass(frozen=True)
class CoarseDown:
    """Broadcast of the root's decision down the BFS tree: accept the pending candidate,
    the next candidate step ``xi`` (6 numbers, rad; None without the coarse step), stop."""

    src: int
    cycle: int
    accept: bool
    xi: tuple[float, ...] | None
    stop: bool

    kind = "cdown"


@dataclass(frozen=True)
class FrameFix:
    """Beyond the paper (``estimation.lti_frames``; schemes/frames.py): the LTI
    frame rotations the sender learnt after its Init_cmd went out, sent once per new rotation so
    that the rest of a frame learns it too."""

    src: int
    fixes: tuple[tuple[int, float], ...]

    kind = "fix"


@dataclass(frozen=True)
class DgsState:
    """DGS (BASELINES.md 1.4; :mod:`uavrel.schemes.baseline_node`): the sender's value after its
    update in sweep ``sweep`` of stage ``stage`` -- stage 0 its relaxed rotation ``M`` (9 numbers,
    row-major), later stages ``delta = (theta, t)`` (6). Sent only after an update, so it is also
    the initialised flag of the reference code."""

    src: int
    stage: int
    sweep: int
    values: tuple[float, ...]

    kind = "dgs"


@dataclass(frozen=True)
class AsappState:
    """ASAPP (BASELINES.md 2.3): the sender's relaxed pose after its ``k``-th update, ``Y`` (9
    numbers, row-major, O(3)) then ``p`` (3), and the scales of its own bearings ``(j, s_ij)``."""

    src: int
    k: int
    x: tuple[float, ...]
    scales: tuple[tuple[int, float], ...] = ()

    kind = "asapp"


#: Numbers a DgsState carries in each stage (0: rotations; then poses).
DGS_VALUES = {0: 9}
DGS_POSE_VALUES = 6

Message = InitCmd | StateRefresh | CoarseUp | CoarseDown | FrameFix | DgsState | AsappState


def _finite(*xs: object) -> bool:
    return all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in xs)


def _uid(x: object) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 1


def _count(x: object) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def check_message(m: object) -> None:
    """Raise ValueError unless ``m`` is a well-formed radio message: ids >= 1, counters >= 0, every
    number finite, standard deviations > 0, a trust level of :data:`TRUST_LEVELS`. What the codec
    guarantees of every message it decodes (tests/test_fuzz_wire.py holds it to that)."""
    def need(ok: bool, what: str) -> None:
        if not ok:
            raise ValueError(f"bad {what}")

    need(isinstance(m, (InitCmd, StateRefresh, CoarseUp, CoarseDown, FrameFix, DgsState, AsappState)),
         "message type")
    need(_uid(m.src), "src")
    if isinstance(m, DgsState):
        need(_count(m.stage) and _count(m.sweep), "dgs counters")
        need(isinstance(m.values, tuple) and len(m.values) == DGS_VALUES.get(m.stage, DGS_POSE_VALUES)
             and _finite(*m.values), "dgs values")
    if isinstance(m, AsappState):
        need(_count(m.k), "asapp counter")
        need(isinstance(m.x, tuple) and len(m.x) == 12 and _finite(*m.x), "asapp pose")
        need(all(_uid(j) and _finite(v) and v >= 0 for j, v in m.scales), "asapp scales")
    if isinstance(m, (InitCmd, StateRefresh)):
        need(isinstance(m.pose, Pose) and np.all(np.isfinite(m.pose.R)) and np.all(np.isfinite(m.pose.t)), "pose")
    if isinstance(m, StateRefresh):
        need(_count(m.iteration), "iteration")
    if isinstance(m, (CoarseUp, CoarseDown)):
        need(_count(m.cycle), "cycle")
        vecs = [m.at_x, m.at_cand] if isinstance(m, CoarseUp) else [m.xi]
        need(all(v is None or (isinstance(v, tuple) and _finite(*v)) for v in vecs), "coarse vector")
    if isinstance(m, CoarseUp):
        need(_count(m.parent) and _count(m.n) and _count(m.n_cand), "coarse counts")
    if isinstance(m, CoarseDown):
        need(isinstance(m.accept, bool) and isinstance(m.stop, bool), "coarse decision")
    if isinstance(m, (InitCmd, FrameFix)):
        need(all(_uid(r) and _finite(a) for r, a in m.fixes), "frame fixes")
    if isinstance(m, FrameFix):
        need(len(m.fixes) > 0, "frame fixes")
    if isinstance(m, InitCmd):
        need(_uid(m.layer), "layer")
        need(all(_uid(r.i) and _uid(r.j) and _finite(r.d_m, r.sigma_m) and r.sigma_m > 0 for r in m.ranges), "range")
        need(all(_uid(d.i) and _uid(d.j) and _finite(*d.u_px, d.sigma_px) and d.sigma_px > 0 for d in m.detections),
             "detection")
        need(m.trust in TRUST_LEVELS and not isinstance(m.trust, bool), "trust level")
        need(m.frame is None or (_uid(m.frame[0]) and _finite(*m.frame[1:])), "frame")
        f = m.features
        need(f is None or (f.keypoints_px.shape == (len(f.descriptors), 2) and np.all(np.isfinite(f.keypoints_px))),
             "features")
