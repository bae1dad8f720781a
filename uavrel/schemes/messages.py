"""Radio messages of the 2023 paper: Init_cmd (section IV-B) and StateRefresh_cmd (V-C).

Init_cmd carries the sender's state, its ranges, detections and (compressed) features;
we add the sender's layer (one small integer) so that a receiver learns its hop count
from UAV 1 without extra traffic, and a trust level: a node whose yaw LTI could not pin down
lets receivers use its position but not its rotation while they initialise, and a node that
could only be placed by a last-resort guess still informs its neighbours once but is never
built upon (not an anchor, not in local graphs). StateRefresh_cmd carries the state and the
iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

from uavrel.graph.measurements import Detection, Range
from uavrel.lie import Pose
from uavrel.sensors.frontend import Features

#: How far receivers may build on a sender's Init_cmd state.
TRUST_FULL = 0        # pose pinned by its measurements to trusted anchors
TRUST_POSITION = 1    # position pinned, yaw ambiguous: use its position, never its rotation
TRUST_NONE = 2        # a last-resort guess: counted and heard, never built upon


@dataclass(frozen=True)
class InitCmd:
    src: int
    pose: Pose
    layer: int
    ranges: tuple[Range, ...]
    detections: tuple[Detection, ...]
    features: Features | None
    trust: int = 0           # TRUST_FULL | TRUST_POSITION | TRUST_NONE (how LTI placed the sender)

    kind = "init"


@dataclass(frozen=True)
class StateRefresh:
    src: int
    iteration: int
    pose: Pose

    kind = "state"


Message = InitCmd | StateRefresh
