"""An online run's periods against issue 17's targets, from its summary.json.

    python tools/online_periods.py [--breakdown] RUN_DIR [RUN_DIR ...]

Prints one row per period (error over all UAVs against the period's centralized solution and
their ratio, UAVs determined, UAVs that ran LTI, rounds, iteration packets per UAV and iteration
virtual time, each also as a share of period 0's), then the targets: every period after the first
needs on average at most 30 % of the first period's iteration packets and time, and the error
over all UAVs stays within 1.5x of the period's centralized solution in every period.

``--breakdown`` reads the run's traces to say where each period's iteration packets go: how many
UAVs iterated and how many sent, the packets of each round (a round is a RIPPLE pair of phases),
how far the UAVs' first iteration moved them from the state they started the period's
iterations at (median and max: a warm start near the period's optimum moves little), and the
states event-triggered sending held back (``estimation.send_threshold_m``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from uavrel.trace import read_run_traces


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


def breakdown(run: Path) -> None:
    """Per period: iterating and sending UAVs, packets per round, first-iteration moves."""
    rows = json.loads((run / "summary.json").read_text())["periods"]
    starts = [r["first_phase"] for r in rows] + [2**62]
    period_of = lambda ph: next(p for p in range(len(rows)) if starts[p] <= ph < starts[p + 1])  # noqa: E731
    traces = read_run_traces(run)
    sends: dict[int, Counter] = defaultdict(Counter)        # period -> round -> StateRefresh_cmds
    senders: dict[int, set] = defaultdict(set)
    iterating: dict[int, set] = defaultdict(set)
    held: Counter = Counter()
    first_move: dict[int, list[float]] = defaultdict(list)
    for name, evs in traces.items():
        if not name.startswith("uav-"):
            continue
        last: dict[int, np.ndarray] = {}
        seen_iter: set[int] = set()
        for e in evs:
            if e["ev"] == "sent" and e["type"] == "state":
                p = period_of(e["phase"])
                senders[p].add(name)
            if e["ev"] != "state":
                continue
            p = period_of(e["phase"])
            t = np.asarray(e["t"], float)
            if e["kind"] == "iterate" and e["active"]:
                iterating[p].add(name)
                rnd = e["iteration"]
                if p not in seen_iter and p in last:
                    first_move[p].append(float(np.linalg.norm(t - last[p])))
                seen_iter.add(p)
                sends[p][rnd] += 0        # the round exists even if nothing was sent in it
            last[p] = t
        # which round each StateRefresh_cmd belonged to: its iteration, from the sender's state records
        it_of_phase = {e["phase"]: e["iteration"] for e in evs if e["ev"] == "state" and e["kind"] == "iterate"}
        for e in evs:
            if e["ev"] == "sent" and e["type"] == "state":
                sends[period_of(e["phase"])][it_of_phase.get(e["phase"], 0)] += 1
        sent_phases = {x["phase"] for x in evs if x["ev"] == "sent" and x["type"] == "state"}
        for e in evs:       # an iteration that sent nothing: event-triggered sending held it back
            if e["ev"] == "state" and e["kind"] == "iterate" and e["active"] and e["phase"] not in sent_phases:
                held[period_of(e["phase"])] += 1
    print(f"{run}: where the iteration packets go")
    print(f"{'p':>3} {'iter':>4} {'sent':>4} {'held':>4} {'move1 med':>9} {'max':>6}  packets per round 1, 2, ...")
    for p in range(len(rows)):
        mv = first_move.get(p, [])
        per_round = " ".join(str(sends[p][k]) for k in sorted(sends[p]))
        print(f"{p:>3} {len(iterating[p]):>4} {len(senders[p]):>4} {held[p]:>4} "
              f"{(np.median(mv) if mv else float('nan')):9.3f} {(max(mv) if mv else float('nan')):6.3f}  {per_round}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--breakdown", action="store_true", help="also where each period's iteration packets go "
                    "(reads the run's traces)")
    args = ap.parse_args()
    for run in args.runs:
        report(run)
        if args.breakdown:
            breakdown(run)


if __name__ == "__main__":
    main()
