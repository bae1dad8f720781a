"""The common-view front end interface (paper section III-B.3).

A front end turns a UAV's view into :class:`Features` (keypoints + 256-bit binary
descriptors), which travel in Init_cmd, and the relative pose between two feature
sets is estimated by :func:`uavrel.vision.verify.estimate_relative_pose`. Two
implementations sit behind :class:`FrontEnd`: the synthetic landmark one
(`uavrel.sensors.synthetic`) and the rendered-image ORB one (`uavrel.vision`).

Features are *already quantised* when produced (keypoints on the codec's grid), so
the compressed copy a neighbour receives decodes to exactly the same arrays and every
node that matches the same pair computes the same edge.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from uavrel.lie import Pose

#: Keypoint quantisation step of the wire format (pixels).
KEYPOINT_STEP_PX = 1.0 / 8.0


def quantise_keypoints(uv: np.ndarray) -> np.ndarray:
    """Round keypoints to the wire grid so a decoded copy is bit-identical."""
    return (np.round(np.asarray(uv, dtype=np.float64) / KEYPOINT_STEP_PX) * KEYPOINT_STEP_PX).astype(np.float32)


@dataclass(frozen=True)
class Features:
    """One image's features: keypoints (n,2) float32 pixels, descriptors (n,32) uint8.

    ``up_body`` (3,) float32, optional: the gravity "up" direction in the body frame as the
    UAV's IMU measures it at the image time (roll/pitch). It travels with the features so a
    verifier can reject relative poses that do not map one camera's up onto the other's.

    ``response`` (n,) float32, optional: the detector's corner strength of each feature, which a
    feature budget ranks by (:mod:`uavrel.sensors.sendpolicy`); it is not sent.
    ``coder``: the wire encoding the codec writes these features in (:mod:`uavrel.vision.codec`):
    ``"f2"`` (1/8 px keypoints, zlib; 32-byte descriptors), ``"zlib"`` or ``"lzma"`` (format F3: any
    power-of-two keypoint step, descriptors of 1-32 bytes, the keypoint block entropy-coded by that
    compressor). A decoded copy carries the coder it was written in.
    """

    keypoints_px: np.ndarray
    descriptors: np.ndarray
    up_body: np.ndarray | None = None
    response: np.ndarray | None = None
    coder: str = "f2"

    def __len__(self) -> int:
        return int(self.keypoints_px.shape[0])


class FrontEnd(Protocol):
    """Produces the features a UAV extracts from its camera at a given true pose."""

    def features(self, uav_id: int, T_wb: Pose, period: int) -> Features: ...
