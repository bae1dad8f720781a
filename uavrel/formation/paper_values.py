"""The 2018 paper's published tracking figures (Tables III and IV), as data.

Average localisation error (m) of WCKF, ARAP, EKF and SDP over 30 runs of 100 slots (Table III)
and over slots 50-100 (Table IV), with the improvement the paper prints beside them.
:func:`improvement_from_errors` recomputes that improvement from the printed errors (WCKF
against the best of ARAP, EKF, SDP): it matches the printed figure in seven of the eight
rows; at R = 55 m, sigma = 5 m Table III prints 32.5 % where its own errors (ARAP 2.87 m,
WCKF 1.79 m) give 37.6 %. The tables show both.
"""

from __future__ import annotations

#: (R m, sigma m) -> {"pct": printed improvement %, method: error m}
TABLE3: dict[tuple[int, int], dict[str, float]] = {
    (55, 1): {"pct": 21.6, "wckf": 0.98, "arap": 1.32, "ekf": 1.25, "sdp": 1.35},
    (55, 5): {"pct": 32.5, "wckf": 1.79, "arap": 2.87, "ekf": 3.14, "sdp": 3.67},
    (45, 1): {"pct": 27.9, "wckf": 1.58, "arap": 2.19, "ekf": 3.91, "sdp": 4.68},
    (45, 5): {"pct": 35.9, "wckf": 3.28, "arap": 6.36, "ekf": 5.12, "sdp": 7.36},
}
TABLE4: dict[tuple[int, int], dict[str, float]] = {
    (55, 1): {"pct": 28.2, "wckf": 1.35, "arap": 1.88, "ekf": 1.92, "sdp": 1.91},
    (55, 5): {"pct": 41.0, "wckf": 2.32, "arap": 3.93, "ekf": 4.28, "sdp": 5.62},
    (45, 1): {"pct": 48.2, "wckf": 2.14, "arap": 4.13, "ekf": 5.91, "sdp": 7.33},
    (45, 5): {"pct": 46.5, "wckf": 4.27, "arap": 7.98, "ekf": 12.55, "sdp": 14.71},
}
BASELINES = ("arap", "ekf", "sdp")


def improvement_from_errors(row: dict[str, float]) -> float:
    """100 (best baseline - WCKF) / best baseline, from a row's printed errors."""
    best = min(row[m] for m in BASELINES)
    return 100.0 * (best - row["wckf"]) / best


def paper_row(table: int, R: float, sigma: float) -> dict[str, float] | None:
    return (TABLE3 if table == 3 else TABLE4).get((int(R), int(sigma)))
