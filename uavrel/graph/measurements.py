"""Measurement records: the edges of the observation graph.

Conventions (DESIGN.md, measurements.json): a ``Detection`` (i, j) is the pixel where
UAV i's camera saw UAV j's centre; a ``CommonView`` (i, j) holds R_ij = R_i^T R_j and
the unit vector from i to j in i's body frame, so t_j - t_i ~= d_ij R_i t_dir_ij.
A ``Range`` is symmetric and stored once per unordered pair with i < j.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from uavrel.lie import Pose, R_from_quat, quat_from_R


@dataclass(frozen=True)
class Range:
    i: int
    j: int
    d_m: float
    sigma_m: float

    def to_dict(self) -> dict:
        return {"i": self.i, "j": self.j, "d_m": self.d_m, "sigma_m": self.sigma_m}


@dataclass(frozen=True)
class Detection:
    i: int
    j: int
    u_px: tuple[float, float]
    sigma_px: float

    def to_dict(self) -> dict:
        return {"i": self.i, "j": self.j, "u_px": list(self.u_px), "sigma_px": self.sigma_px}


@dataclass(frozen=True)
class CommonView:
    i: int
    j: int
    R_ij: np.ndarray            # (3,3) R_i^T R_j
    t_dir_ij: np.ndarray        # (3,) unit, i's body frame
    d_m: float                  # range used to restore the scale (eq. 7)
    sigma_rot_rad: float
    sigma_dir_rad: float
    sigma_d_m: float
    inliers: int

    def to_dict(self) -> dict:
        return {
            "i": self.i, "j": self.j, "q_ij": [float(x) for x in quat_from_R(self.R_ij)],
            "t_dir_ij": [float(x) for x in self.t_dir_ij], "d_m": self.d_m,
            "sigma_rot_deg": float(np.degrees(self.sigma_rot_rad)),
            "sigma_dir_deg": float(np.degrees(self.sigma_dir_rad)), "sigma_d_m": self.sigma_d_m,
            "inliers": self.inliers,
        }

    @staticmethod
    def from_dict(d: dict) -> "CommonView":
        return CommonView(
            int(d["i"]), int(d["j"]), R_from_quat(np.asarray(d["q_ij"])), np.asarray(d["t_dir_ij"], dtype=float),
            float(d["d_m"]), float(np.radians(d["sigma_rot_deg"])), float(np.radians(d["sigma_dir_deg"])),
            float(d["sigma_d_m"]), int(d["inliers"]),
        )


@dataclass(frozen=True)
class PosePrior:
    """Soft anchor of one pose (used to fix the gauge of PBM local problems)."""

    i: int
    pose: Pose
    sigma_rot_rad: float
    sigma_t_m: float


@dataclass(frozen=True)
class PositionPrior:
    """A measured position of one pose (a GNSS fix, uavrel/sensors/gnss.py), per-axis std ``sigma_m``."""

    i: int
    t_m: tuple[float, float, float]
    sigma_m: float


@dataclass
class MeasurementSet:
    """All the edges a problem uses, by type."""

    ranges: list[Range] = field(default_factory=list)
    detections: list[Detection] = field(default_factory=list)
    common_views: list[CommonView] = field(default_factory=list)

    def between(self, nodes: set[int]) -> "MeasurementSet":
        """The edges whose both ends are in ``nodes``."""
        return MeasurementSet(
            [m for m in self.ranges if m.i in nodes and m.j in nodes],
            [m for m in self.detections if m.i in nodes and m.j in nodes],
            [m for m in self.common_views if m.i in nodes and m.j in nodes],
        )

    def touching(self, node: int, others: set[int]) -> "MeasurementSet":
        """The edges between ``node`` and any of ``others``."""
        def ok(m) -> bool:
            return (m.i == node and m.j in others) or (m.j == node and m.i in others)
        return MeasurementSet(
            [m for m in self.ranges if ok(m)], [m for m in self.detections if ok(m)],
            [m for m in self.common_views if ok(m)],
        )

    def without(self, types: "tuple[str, ...] | frozenset[str]") -> "MeasurementSet":
        """The same edges with the types named in ``types`` left out ("distance", "detection",
        "common_view", as :meth:`counts` names them)."""
        if not types:
            return self
        return MeasurementSet([] if "distance" in types else self.ranges,
                              [] if "detection" in types else self.detections,
                              [] if "common_view" in types else self.common_views)

    def extend(self, other: "MeasurementSet") -> None:
        self.ranges.extend(other.ranges)
        self.detections.extend(other.detections)
        self.common_views.extend(other.common_views)

    def counts(self) -> dict[str, int]:
        return {"distance": len(self.ranges), "detection": len(self.detections), "common_view": len(self.common_views)}

    def to_dict(self) -> dict:
        return {
            "uwb": [m.to_dict() for m in self.ranges],
            "detection": [m.to_dict() for m in self.detections],
            "common_view": [m.to_dict() for m in self.common_views],
        }

    @staticmethod
    def from_dict(d: dict) -> "MeasurementSet":
        return MeasurementSet(
            [Range(int(m["i"]), int(m["j"]), float(m["d_m"]), float(m["sigma_m"])) for m in d.get("uwb", [])],
            [Detection(int(m["i"]), int(m["j"]), tuple(m["u_px"]), float(m["sigma_px"])) for m in d.get("detection", [])],
            [CommonView.from_dict(m) for m in d.get("common_view", [])],
        )
