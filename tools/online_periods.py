"""An online run's periods against issue 17's targets, from its summary.json.

    python tools/online_periods.py RUN_DIR [RUN_DIR ...]

Prints one row per period (error over all UAVs against the period's centralized solution and
their ratio, UAVs determined, UAVs that ran LTI, rounds, iteration packets per UAV and iteration
virtual time, each also as a share of period 0's), then the targets: every period after the first
needs on average at most 30 % of the first period's iteration packets and time, and the error
over all UAVs stays within 1.5x of the period's centralized solution in every period.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def report(run: Path) -> None:
    s = json.loads((run / "summary.json").read_text())
    rows = s.get("periods")
    if not rows:
        sys.exit(f"{run}: summary.json has no periods (a single-period run)")
    p0 = rows[0]
    print(f"{run}: {s['scheme']} {s['model']}, {s['n_uavs']} UAVs, {len(rows)} periods")
    print(f"{'p':>3} {'rmse_all':>9} {'central':>9} {'ratio':>6} {'det':>4} {'lti':>4} {'rnds':>4} "
          f"{'itpk/uav':>8} {'%p0':>5} {'it_ms':>7} {'%p0':>5}")
    pk, tm, ratios = [], [], []
    for r in rows:
        ra, rc = r["rmse_all"]["rmse_t_m"], r["centralized_rmse_all"]["rmse_t_m"]
        ratio = ra / rc if rc else float("nan")
        fp = r["iteration_packets_per_uav_mean"] / p0["iteration_packets_per_uav_mean"]
        ft = r["iteration_virtual_time_ms"] / p0["iteration_virtual_time_ms"]
        ratios.append(ratio)
        if r["period"] > 0:
            pk.append(fp)
            tm.append(ft)
        print(f"{r['period']:>3} {ra:9.3f} {rc:9.3f} {ratio:6.2f} {r['n_determined']:>4} {r['n_lti']:>4} "
              f"{r['rounds']:>4} {r['iteration_packets_per_uav_mean']:8.2f} {100 * fp:5.0f} "
              f"{r['iteration_virtual_time_ms']:7.1f} {100 * ft:5.0f}")
    if pk:
        mp, mt = 100 * sum(pk) / len(pk), 100 * sum(tm) / len(tm)
        print(f"periods 1-{len(rows) - 1}: iteration packets {mp:.1f} % of period 0 on average (max {100 * max(pk):.0f} %), "
              f"iteration time {mt:.1f} % (max {100 * max(tm):.0f} %): target <= 30 %: "
              f"{'met' if mp <= 30 and mt <= 30 else 'not met'}")
    worst = max(ratios)
    bad = sum(1 for x in ratios if x > 1.5)
    print(f"error over all UAVs / centralized: worst {worst:.2f}x (period {ratios.index(worst)}), "
          f"{bad} of {len(ratios)} periods above 1.5x: target: {'met' if bad == 0 else 'not met'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    for run in ap.parse_args().runs:
        report(run)


if __name__ == "__main__":
    main()
