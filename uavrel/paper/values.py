"""The 2023 paper's published figures (Tables I and II), as data.

Copied from the paper's section VI (Table I: local graphs, NBM and PBM; Table II: accuracy and
time of each method). Keys: swarm size, then model or method. The paper gives Figs. 9 and 12 as
plots only, without values.
"""

from __future__ import annotations

#: Table I: mean edges per UAV in a local graph by type, and the local-graph build time (ms).
TABLE1: dict[int, dict[str, dict[str, float]]] = {
    10: {"nbm": {"distance": 3.8, "detection": 2.5, "common_view": 2.1, "time_ms": 10},
         "pbm": {"distance": 6, "detection": 4.1, "common_view": 3.5, "time_ms": 10}},
    20: {"nbm": {"distance": 3.95, "detection": 2.85, "common_view": 2.5, "time_ms": 14},
         "pbm": {"distance": 9, "detection": 3.9, "common_view": 4, "time_ms": 15}},
    100: {"nbm": {"distance": 4.1, "detection": 3.0, "common_view": 2.5, "time_ms": 34},
          "pbm": {"distance": 9, "detection": 3.9, "common_view": 4, "time_ms": 39}},
}

#: Table II: translation RMSE (m, eq. 14), rotation RMSE (deg, eq. 15) and time (ms), over all UAVs.
TABLE2: dict[int, dict[str, tuple[float, float, float]]] = {
    5: {"centralized": (0.10, 5.5, 30), "dgs": (0.08, 1.8, 14), "asapp": (0.07, 2.0, 12),
        "parallel": (0.24, 5.4, 16), "sequential": (0.11, 4.9, 29), "ripple": (0.16, 5.0, 17)},
    10: {"centralized": (0.16, 8.1, 208), "dgs": (0.24, 6.4, 20), "asapp": (0.22, 5.4, 26),
         "parallel": (0.29, 7.6, 23), "sequential": (0.21, 6.2, 71), "ripple": (0.21, 6.2, 20)},
    20: {"centralized": (0.18, 7.5, 2167), "dgs": (0.55, 6.9, 364), "asapp": (0.35, 6.9, 89),
         "parallel": (0.30, 7.1, 59), "sequential": (0.26, 7.0, 389), "ripple": (0.26, 6.9, 64)},
    100: {"centralized": (0.26, 7.4, 13404), "dgs": (0.61, 9.1, 2305), "asapp": (0.59, 8.8, 247),
          "parallel": (0.39, 7.5, 206), "sequential": (0.37, 7.5, 19614), "ripple": (0.37, 7.4, 219)},
}

#: Table II's row names, in the paper's wording, for the methods uavrel runs and those it does not.
METHOD_LABELS = {"centralized": "Centralized", "parallel": "PBM Parallel", "sequential": "PBM Sequential",
                 "ripple": "PBM RIPPLE", "dgs": "DGS", "asapp": "ASAPP"}
#: Table II's distributed baselines (uavrel/schemes/baseline_node.py), and the methods uavrel lacks.
BASELINES = ("dgs", "asapp")
NOT_BUILT: tuple[str, ...] = ()

#: Table III (section VI-D, 10 UAVs, PBM + RIPPLE): translation RMSE (m) and rotation RMSE (deg)
#: with every measurement type, and with one type absent.
TABLE3: dict[str, tuple[float, float]] = {
    "full": (0.21, 6.2), "no_uwb": (0.38, 7.8), "no_detection": (0.28, 10.6), "no_common_view": (0.37, 11.1),
}
TABLE3_LABELS = {"full": "Proposed Method", "no_uwb": "Without UWB", "no_detection": "Without Detection",
                 "no_common_view": "Without Common View"}

#: Fig. 14 (section VI-F, 20 UAVs, PBM + RIPPLE, k UAVs GNSS-initialised) is a plot without values;
#: its text's claim, which the table checks.
FIG14_CLAIM = ("with more GNSS-initialised UAVs both the accuracy and the convergence speed improve, and the "
               "accuracy stops improving beyond a threshold (initialisation and measurement noise)")

#: Fig. 13 (section VI-E, 20 UAVs under Brownian motion, NBM and PBM + RIPPLE) is a plot without
#: values; its text's claims, which the table checks.
FIG13_CLAIM = ("as the UAVs scatter, the UWB and common-view edges fall sharply and detection edges change "
               "slightly (13d); the error of both methods grows as the network thins, and PBM + RIPPLE "
               "tolerates the sparsity better than NBM + RIPPLE (13e)")
