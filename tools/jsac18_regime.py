"""What the 2018 tracking regime gives a filter to work with, and whether the paper's tables agree.

Measurements behind the closing note of ``uavrel paper jsac18-table3`` (docs/RESULTS.md),
both without running any estimator:

1. The regime (``--regime``, default the paper's expanding swarm) over ``--runs`` runs of the
   benchmark's own motion and ranges (same seeds as the tables): per slot range, the mean
   degree at R = 45 and 55 m (of n - 1 possible), the swarm's extent (largest pairwise
   distance), how far a UAV moves in a slot, and how far a prediction from the *true* past
   positions is off: constant velocity (2 p_{t-1} - p_{t-2}, the filters' motion model with
   perfect state knowledge) and no motion (p_{t-1}). A filter can only gain over a
   snapshot method (ARAP) by what its prediction adds; when the prediction from the true
   states is several times worse than a snapshot's error, the fused estimate is close to the
   snapshot, and the tool prints two bounds on that gain for the snapshot errors given by
   ``--snapshot`` (R:sigma=m, e.g. the ARAP column of our Table III): the snapshot fused with
   the prediction from the true states, and the steady state of a Kalman filter of the
   measured per-slot steps fed by such snapshots (independent Gaussian errors; below).
2. The per-slot step the paper's own margins need under that steady-state bound (how far its
   UAVs may move per slot for its WCKF to gain what it reports over its best baseline).
3. The paper's Tables III and IV (uavrel/formation/paper_values.py): Table III averages slots
   1-100 and Table IV slots 50-100 of the same runs, so the mean over slots 1-49 implied by the
   two is (100 T3 - 51 T4) / 49; a negative value means the two tables cannot come from the
   same runs. And the improvement recomputed from each table's own errors.

    python tools/jsac18_regime.py
    python tools/jsac18_regime.py --runs 30 --snapshot 55:1=0.65,55:5=3.27,45:1=0.86,45:5=3.63
    python tools/jsac18_regime.py --regime fast
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from uavrel.formation.bench import TrackingSettings
from uavrel.formation.generate import motion_controls, rng_for
from uavrel.formation.paper_values import BASELINES, TABLE3, TABLE4
from uavrel.formation.regime import load_regime


def regime_stats(regime: str, runs: int, seed: int, radii=(45.0, 55.0)) -> dict:
    s = TrackingSettings(motion=load_regime(regime), seed=seed)
    m = s.motion
    n, T = m.n, m.slots
    deg = {R: np.zeros((runs, T)) for R in radii}
    extent = np.zeros((runs, T))
    step = np.full((runs, T), np.nan)
    cv = np.full((runs, T), np.nan)
    still = np.full((runs, T), np.nan)
    iu = np.triu_indices(n, 1)
    for r in range(runs):
        traj, _ = motion_controls(m, rng_for(s.seed, "tracking-motion", r))
        for t in range(T):
            D = np.linalg.norm(traj[t][:, None] - traj[t][None], axis=2)[iu]
            extent[r, t] = D.max()
            for R in radii:
                deg[R][r, t] = 2 * np.count_nonzero(D <= R) / n
            if t >= 1:
                step[r, t] = still[r, t] = np.linalg.norm(traj[t] - traj[t - 1], axis=1).mean()
            if t >= 2:
                cv[r, t] = np.linalg.norm(traj[t] - (2 * traj[t - 1] - traj[t - 2]), axis=1).mean()
    return {"n": n, "slots": T, "dt": m.dt_s, "deg": deg, "extent": extent, "step": step, "cv": cv,
            "still": still}


def print_regime(st: dict, regime: str, runs: int, snapshot: dict[tuple[float, float], float]) -> None:
    T = st["slots"]
    print(f"Regime {regime}: {st['n']} UAVs, {T} slots of {st['dt']:g} s, {runs} runs (the tables' seeds)\n")
    print("| slots | mean degree R = 45 m | mean degree R = 55 m | extent (m) | moved per slot (m) | "
          "CV prediction from true states off (m) |")
    print("|---|---:|---:|---:|---:|---:|")
    for lo, hi in ((0, 10), (10, 50), (50, 100), (0, 100)):
        hi = min(hi, T)
        if lo >= hi:
            continue
        sl = slice(lo, hi)
        print(f"| {lo}-{hi - 1} | {st['deg'][45.0][:, sl].mean():.1f} | {st['deg'][55.0][:, sl].mean():.1f} | "
              f"{st['extent'][:, sl].mean():.1f} | {np.nanmean(st['step'][:, sl]):.2f} | "
              f"{np.nanmean(st['cv'][:, sl]):.2f} |")
    print(f"\n(n - 1 = {st['n'] - 1}: a mean degree of {st['n'] - 1} is a complete graph.)")
    if snapshot:
        # mean 3-D error of an isotropic Gaussian: sigma_axis * sqrt(8 / pi)
        k = np.sqrt(8 / np.pi)
        p_axis = np.nanmean(st["cv"]) / k
        print(f"\nFusion bounds, per axis, independent Gaussian errors (mean 3-D error = per-axis std x "
              f"sqrt(8/pi)); a UAV's step per slot has per-axis std q = {p_axis:.2f} m, the snapshot s_axis:\n"
              "- one step from the true states: the snapshot fused with the prediction from the true past "
              "positions (a filter with a perfect history), 1 / (1/s^2 + 1/q^2);\n"
              "- steady-state filter: a Kalman filter of that random walk fed by the snapshots "
              "(its own estimates carried forward), the fixed point of P = (P + q^2) s^2 / (P + q^2 + s^2).\n")
        print("| setting | snapshot (m) | one step from true states (m) | gain | steady-state filter (m) | gain |")
        print("|---|---:|---:|---:|---:|---:|")
        q2 = p_axis ** 2
        for (R, sg), s in snapshot.items():
            r = (s / k) ** 2
            one = k / np.sqrt(1 / r + 1 / q2)
            x = (q2 + np.sqrt(q2 * q2 + 4 * q2 * r)) / 2            # predicted variance at the fixed point
            ss = k * np.sqrt(x * r / (x + r))
            print(f"| R = {R:g} m, σ = {sg:g} m | {s:.2f} | {one:.2f} | {100 * (s - one) / s:.1f} % | "
                  f"{ss:.2f} | {100 * (s - ss) / s:.1f} % |")


def steady_state_gain(s_axis: float, q_axis: float) -> float:
    """Fractional gain over a snapshot of per-axis std ``s_axis`` of the steady-state Kalman
    filter of a random walk with per-axis step std ``q_axis`` fed by those snapshots."""
    r, q2 = s_axis ** 2, q_axis ** 2
    x = (q2 + np.sqrt(q2 * q2 + 4 * q2 * r)) / 2
    return 1.0 - np.sqrt(x / (x + r))


def step_for_gain(s_axis: float, gain: float) -> float:
    """The per-axis step std at which :func:`steady_state_gain` equals ``gain`` (bisection; the
    gain falls monotonically as the step grows)."""
    lo, hi = 1e-9, 1e4
    for _ in range(200):
        mid = np.sqrt(lo * hi)
        if steady_state_gain(s_axis, mid) > gain:
            lo = mid
        else:
            hi = mid
    return float(np.sqrt(lo * hi))


def print_paper_steps(st: dict) -> None:
    """How little the paper's UAVs must move per slot for its margins to be within the bound."""
    k = np.sqrt(8 / np.pi)
    step = float(np.nanmean(st["step"]))
    speed = step / st["dt"]
    print(f"\nThe paper's own margins against the steady-state bound: the per-slot step (mean 3-D) at which "
          f"the bound's gain over the paper's best baseline equals the paper's improvement (from its errors), "
          f"and the slot length at which this regime's UAVs ({speed:.1f} m/s mean step speed) would step that "
          f"far:\n")
    print("| table | setting | paper best baseline (m) | paper % | step per slot (m) | slot length (s) |")
    print("|---|---|---:|---:|---:|---:|")
    for name, tab in (("III", TABLE3), ("IV", TABLE4)):
        for key, row in tab.items():
            best = min(row[b] for b in BASELINES)
            gain = (best - row["wckf"]) / best
            q = step_for_gain(best / k, gain) * k
            print(f"| {name} | R = {key[0]} m, σ = {key[1]} m | {best:.2f} | {100 * gain:.1f} | {q:.2f} | "
                  f"{q / speed:.3f} |")


def print_paper_consistency() -> None:
    print("\nThe paper's Tables III (slots 1-100) and IV (slots 50-100): mean over slots 1-49 implied by "
          "both, (100 T3 - 51 T4) / 49 (m), and each table's improvement from its own errors:\n")
    print("| setting | method | Table III | Table IV | implied slots 1-49 |")
    print("|---|---|---:|---:|---:|")
    for key in TABLE3:
        for m in ("wckf",) + BASELINES:
            t3, t4 = TABLE3[key][m], TABLE4[key][m]
            imp = (100 * t3 - 51 * t4) / 49
            flag = " (impossible)" if imp < 0 else ""
            print(f"| R = {key[0]} m, σ = {key[1]} m | {m.upper()} | {t3:.2f} | {t4:.2f} | {imp:.2f}{flag} |")
    print("\n| setting | Table III % printed | from its errors | Table IV % printed | from its errors |")
    print("|---|---:|---:|---:|---:|")
    for key in TABLE3:
        row = []
        for tab in (TABLE3, TABLE4):
            best = min(tab[key][b] for b in BASELINES)
            row += [f"{tab[key]['pct']:.1f}", f"{100 * (best - tab[key]['wckf']) / best:.1f}"]
        print(f"| R = {key[0]} m, σ = {key[1]} m | " + " | ".join(row) + " |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--regime", default="expanding")
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=2018)
    ap.add_argument("--snapshot", default="", help="R:sigma=metres,... snapshot errors for the fusion bound")
    a = ap.parse_args(argv)
    snap: dict[tuple[float, float], float] = {}
    try:
        for item in filter(None, a.snapshot.split(",")):
            key, val = item.split("=")
            R, sg = key.split(":")
            snap[(float(R), float(sg))] = float(val)
        regime = load_regime(a.regime)
    except (ValueError, OSError) as exc:
        print(f"jsac18_regime: {exc}", file=sys.stderr)
        return 2
    del regime
    st = regime_stats(a.regime, a.runs, a.seed)
    print_regime(st, a.regime, a.runs, snap)
    print_paper_steps(st)
    print_paper_consistency()
    return 0


if __name__ == "__main__":
    sys.exit(main())
