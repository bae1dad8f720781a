"""An online run's periods against the online targets (packets and time per period against period 0's,
error against that period's centralized solution), from its summary.json.

    python tools/online_periods.py [--breakdown] [--carry] [--against REF_RUN] RUN_DIR [RUN_DIR ...]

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

``--against REF_RUN`` divides by REF_RUN's period 0 instead (an option that also cheapens period
0 would otherwise flatter its own later periods). ``--carry`` says how good each later period's
start is: the last period's end held, the state the initialisation left, and the period's end,
against the period's truth, as poses in UAV 1's frame and as relative poses between neighbours.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from uavrel.lie import Pose
from uavrel.trace import read_run_traces


def periods_of(run: Path) -> list[dict]:
    """summary.json's ``periods`` of ``run`` (exits with one line if it has none)."""
    try:
        rows = json.loads((run / "summary.json").read_text()).get("periods")
    except (OSError, ValueError) as exc:
        sys.exit(f"{run}: no readable summary.json ({exc})")
    if not rows:
        sys.exit(f"{run}: summary.json has no periods (a single-period run)")
    return rows


def report(run: Path, against: Path | None = None) -> None:
    rows = periods_of(run)
    s = json.loads((run / "summary.json").read_text())
    # the shares' denominator: this run's period 0, or another run's (an option that also cheapens
    # period 0 -- event-triggered sending, released slots -- would otherwise flatter its later periods)
    p0 = periods_of(against)[0] if against is not None else rows[0]
    print(f"{run}: {s['scheme']} {s['model']}, {s['n_uavs']} UAVs, {len(rows)} periods; shares of "
          f"{'the period 0 of ' + str(against) if against is not None else 'its own period 0'} "
          f"({p0['iteration_packets_per_uav_mean']:.2f} packets per UAV, {p0['iteration_virtual_time_ms']:.1f} ms)")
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
        print(f"periods 1-{len(rows) - 1}: iteration packets {mp:.1f} % of the reference period 0 on average (max {100 * max(pk):.0f} %), "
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


def carry(run: Path) -> None:
    """What a later period starts from, against the period's truth (RMS over UAVs 2..N, metres): the
    last period's end state held (what a carried UAV keeps), the state the period's initialisation
    left (reanchored, or the carried prediction with ``carry: estimate``) and the period's end; each
    as a pose in UAV 1's frame and as relative poses between UAVs within 30 m (the error a per-UAV
    quantity shares -- UAV 1's own motion, the frame's -- cancels in these)."""
    truth = json.loads((run / "truth.json").read_text())["periods"]
    T = [{int(k): Pose.from_dict(v) for k, v in p["poses"].items()} for p in truth]
    end: dict[tuple[int, int], Pose] = {}
    start: dict[tuple[int, int], Pose] = {}
    for name, evs in read_run_traces(run).items():
        if not name.startswith("uav-"):
            continue
        i = int(name[4:])
        for e in evs:
            if e["ev"] in ("period_end", "final") and e.get("pose") is not None:
                end[(int(e.get("period", 0)), i)] = Pose.from_dict(e["pose"])
                if e.get("lti_pose") is not None:
                    start[(int(e.get("period", 0)), i)] = Pose.from_dict(e["lti_pose"])
    rel = lambda a, b: a.inverse().compose(b).t     # noqa: E731
    rms = lambda v: float(np.sqrt(np.mean(np.square(v)))) if v else float("nan")   # noqa: E731
    print(f"{run}: what the periods start from, against each period's truth (RMS, m)")
    print(f"{'p':>3} {'held':>6} {'start':>6} {'end':>6}   relative: {'held':>6} {'start':>6} {'end':>6}")
    tot: dict[str, list[float]] = defaultdict(list)
    for p in range(1, len(T)):
        ab: dict[str, list[float]] = defaultdict(list)
        rl: dict[str, list[float]] = defaultdict(list)
        ids = [i for i in T[p] if i != 1 and (p - 1, i) in end and (p, i) in end and (p, i) in start]
        for i in ids:
            for k, X in (("held", end[(p - 1, i)]), ("start", start[(p, i)]), ("end", end[(p, i)])):
                ab[k].append(float(np.linalg.norm(X.t - T[p][i].t)))
            for j in ids:
                if j != i and np.linalg.norm(T[p][i].t - T[p][j].t) <= 30.0:
                    truth_ij = rel(T[p][i], T[p][j])
                    for k, (A, B) in (("held", (end[(p - 1, i)], end[(p - 1, j)])), ("start", (start[(p, i)], start[(p, j)])),
                                      ("end", (end[(p, i)], end[(p, j)]))):
                        rl[k].append(float(np.linalg.norm(rel(A, B) - truth_ij)))
        for k in ("held", "start", "end"):
            tot["a" + k] += ab[k]
            tot["r" + k] += rl[k]
        print(f"{p:>3} {rms(ab['held']):6.3f} {rms(ab['start']):6.3f} {rms(ab['end']):6.3f}             "
              f"{rms(rl['held']):6.3f} {rms(rl['start']):6.3f} {rms(rl['end']):6.3f}")
    print(f"all {rms(tot['aheld']):6.3f} {rms(tot['astart']):6.3f} {rms(tot['aend']):6.3f}             "
          f"{rms(tot['rheld']):6.3f} {rms(tot['rstart']):6.3f} {rms(tot['rend']):6.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--breakdown", action="store_true", help="also where each period's iteration packets go "
                    "(reads the run's traces)")
    ap.add_argument("--against", type=Path, help="shares of this run's period 0 instead of each run's own "
                    "(e.g. the paper configuration's, for an option that also cheapens period 0)")
    ap.add_argument("--carry", action="store_true", help="also what each later period starts from against "
                    "its truth: the held end of the last period, the initialised start, the end (reads the traces)")
    args = ap.parse_args()
    for run in args.runs:
        report(run, args.against)
        if args.breakdown:
            breakdown(run)
        if args.carry:
            carry(run)


if __name__ == "__main__":
    main()
