"""Radio messages of the 2023 paper: Init_cmd (section IV-B) and StateRefresh_cmd (V-C).

Init_cmd carries the sender's state, its ranges, detections and (compressed) features;
we add the sender's layer (one small integer) so that a receiver learns its hop count
from UAV 1 without extra traffic, and one flag: a node that LTI could only place by a
last-resort guess (yaw or position not pinned by any visual link) still informs its
neighbours once, but says so, and they neither initialise from it nor put it in their local
graphs. StateRefresh_cmd carries the state and the iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

from uavrel.graph.measurements import Detection, Range
from uavrel.lie import Pose
from uavrel.sensors.frontend import Features


@dataclass(frozen=True)
class InitCmd:
    src: int
    pose: Pose
    layer: int
    ranges: tuple[Range, ...]
    detections: tuple[Detection, ...]
    features: Features | None
    guess: bool = False      # placed by a last-resort guess: receivers must not build on it

    kind = "init"


@dataclass(frozen=True)
class StateRefresh:
    src: int
    iteration: int
    pose: Pose

    kind = "state"


Message = InitCmd | StateRefresh
