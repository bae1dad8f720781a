"""Accuracy metrics: translation RMSE (eq. 14), rotation RMSE (eq. 15), geodesic rotation error.

Eq. 15 differences Euler angles; each difference is wrapped into (-180, 180] (DESIGN.md
correction). Estimates and truth are both in UAV 1's body frame, so no alignment is done:
the root is the gauge. RMSEs are over the nodes given (e.g. the determined ones).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from uavrel.lie import Pose, geodesic_deg, wrap_angle_deg, ypr_from_R


@dataclass(frozen=True)
class Accuracy:
    n: int
    rmse_t_m: float
    rmse_r_deg: float
    rmse_r_geodesic_deg: float

    def to_dict(self) -> dict:
        return {"n": self.n, "rmse_t_m": self.rmse_t_m, "rmse_r_deg": self.rmse_r_deg,
                "rmse_r_geodesic_deg": self.rmse_r_geodesic_deg}


def accuracy(est: Mapping[int, Pose], truth: Mapping[int, Pose], ids: Iterable[int] | None = None) -> Accuracy:
    """RMSEs over ``ids`` (default: every id with an estimate)."""
    ids = sorted(est if ids is None else [i for i in ids if i in est])
    if not ids:
        return Accuracy(0, float("nan"), float("nan"), float("nan"))
    # one stacked array per quantity: this runs once per round of every run (summary.per_round)
    R_est = np.array([est[i].R for i in ids])
    R_true = np.array([truth[i].R for i in ids])
    dt = np.array([est[i].t for i in ids]) - np.array([truth[i].t for i in ids])
    d_ang = wrap_angle_deg(np.degrees(ypr_from_R(R_est)) - np.degrees(ypr_from_R(R_true)))
    geo = geodesic_deg(R_est, R_true)
    return Accuracy(
        len(ids),
        float(np.sqrt(np.mean(np.sum(dt**2, axis=1)))),
        float(np.sqrt(np.mean(np.sum(d_ang**2, axis=1)))),
        float(np.sqrt(np.mean(geo**2))),
    )


def distance_between(a: Mapping[int, Pose], b: Mapping[int, Pose], ids: Iterable[int] | None = None) -> Accuracy:
    """The same RMSEs between two estimates (e.g. distributed vs centralized)."""
    return accuracy(a, b, ids)
