"""Figures of the two-level correction: PBM+RIPPLE with and without the two-level correction, vs centralized.

    OPENBLAS_NUM_THREADS=1 python tools/bench_coarse.py scenarios/paper-20.yaml --seeds 1 2 3 4
    OPENBLAS_NUM_THREADS=1 python tools/bench_coarse.py scenarios/paper-100.yaml --seeds 1 2 3 4

Per seed and configuration: translation / rotation RMSE as a ratio to the centralized solution
(over the determined nodes), distance to the centralized solution, rounds, iteration-phase
packets and bytes per UAV (sync = the convergecast/broadcast share), iteration virtual time,
and the iteration virtual time at which both ratios first reached 1.10 (per-round records).
``xt_w xR_w``: the same ratios over the *well-determined* UAVs only (``Observability.well_determined``:
marginal std at the truth at most 5 deg and 5 m; the summary's "determined" allows 30 deg / 50 m,
and a few UAVs near that limit can dominate either RMSE), with their count.
"""

from __future__ import annotations

import argparse

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads()

from uavrel.experiment import Config, Experiment  # noqa: E402
from uavrel.metrics import accuracy  # noqa: E402
from uavrel.schemes.variants import VARIANTS  # noqa: E402

from _scenarios import load_seeds  # noqa: E402  (tools/, beside this script)

DEFAULT_VARIANTS = (None, "coarse", "coarse+polish", "cells", "cells+polish", "cells+hist+polish", "fine+hist+polish", "polish")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--variants", nargs="+", default=[v or "none" for v in DEFAULT_VARIANTS],
                    choices=["none", *VARIANTS])
    a = ap.parse_args()
    scenarios = load_seeds(a.scenario, a.seeds)
    print("seed variant          xt    xR   dc_t(m) dc_R(deg) rounds iter_pk/UAV sync_pk/UAV iter_B/UAV "
          "iter_vt(ms) vt_to_1.10(ms)  xt_w  xR_w (n_w)")
    for seed in a.seeds:
        exp = Experiment(scenarios[seed])
        crec, c = exp.run(Config("centralized", "pbm"))
        obs = exp.observability()
        well = obs.well_determined(sorted(crec.states))
        cw = accuracy(crec.states, exp.truth, well)
        print(f"{seed:4d} centralized   t {c['rmse_t_m']:.3f} m  R {c['rmse_r_deg']:.3f} deg  "
              f"determined {c['n_determined']}/{c['n_uavs']}  well-determined {len(well)}: "
              f"t {cw.rmse_t_m:.3f} m  R {cw.rmse_r_deg:.3f} deg", flush=True)
        for v in a.variants:
            v = None if v == "none" else v
            rec, r = exp.run(Config("ripple", "pbm", v))
            rw = accuracy(rec.states, exp.truth, well)
            xt, xr = r["rmse_t_m"] / c["rmse_t_m"], r["rmse_r_deg"] / c["rmse_r_deg"]
            lti = r["lti_virtual_time_ms"]
            hit = next((row["virtual_time_ms"] - lti for row in r["per_round"]
                        if row["rmse_t_m"] <= 1.1 * c["rmse_t_m"] and row["rmse_r_deg"] <= 1.1 * c["rmse_r_deg"]), None)
            d = r["distance_to_centralized"]
            print(f"{seed:4d} {v or 'plain':<15} {xt:5.2f} {xr:5.2f} {d['rmse_t_m']:8.3f} {d['rmse_r_deg']:9.3f} "
                  f"{r['rounds']:6d} {r['packets']['iteration_per_uav_mean']:11.1f} "
                  f"{r['packets']['sync_per_uav_mean']:11.1f} {r['bytes']['iteration_per_uav_mean']:10.0f} "
                  f"{r['iteration_virtual_time_ms']:11.0f} {'-' if hit is None else f'{hit:.0f}':>14} "
                  f"{rw.rmse_t_m / cw.rmse_t_m:5.2f} {rw.rmse_r_deg / cw.rmse_r_deg:5.2f} ({len(well)})", flush=True)


if __name__ == "__main__":
    main()
