"""The 2023 paper's orderings, per seed and on the mean over seeds.

    OPENBLAS_NUM_THREADS=1 python tools/bench_orderings.py scenarios/paper-20.yaml --seeds 1 2 3 4
    OPENBLAS_NUM_THREADS=1 python tools/bench_orderings.py scenarios/paper-100.yaml --seeds 1
    ... --set estimation.lti_refine=false     (LTI's placement as the paper gives it)

For each seed: the centralized RMSE (over the determined UAVs), PBM+RIPPLE's RMSE as a ratio to
it (paper: 1.42-1.44x, criterion <= 1.5x), PBM's against NBM's translation RMSE under each scheme
(criterion: PBM below), and NBM's translation RMSE at the virtual time PBM stopped (the
comparison at equal time), RIPPLE's iteration virtual time as a ratio to parallel's (<= 1.2) and
to sequential's (<= 0.3), the same two ratios under the paper's time accounting (section V-C,
uavrel/schemes/paper_time.py: Δ·s per parallel phase, Δ_L·s per RIPPLE phase, every node every
sequential round; from the same runs, whichever ``time.accounting`` heads the summaries), and the
iteration packets per UAV of RIPPLE and parallel (RIPPLE below);
then, per PBM scheme, its iteration phases and rounds and how its virtual time splits into
compute (the slowest active node's compute time, summed over phases) and air time (TDMA slots and
latency): RIPPLE spends two phases per round plus the layers' wavefront, so it is at most as
fast as parallel only where air time dominates or it needs far fewer rounds. The "air-only"
RIPPLE/parallel ratio is that of air time alone, from the same runs: the ratio an infinitely
fast onboard computer would see (compute time does not change the states).
Virtual times use the scenario's compute clock: modelled by default (uavrel/workmeter.py), so
every figure repeats exactly; with ``--set time.compute=measured`` they come from measured CPU
time -- run that on a quiet machine with ``--repeat 5`` for medians (a ratio near a threshold
moved by +-25% between single runs on sparse-100).
"""

from __future__ import annotations

import argparse

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads()

import numpy as np  # noqa: E402

from uavrel.experiment import Config, Experiment  # noqa: E402
from uavrel.schemes.schedule import LTI_KINDS  # noqa: E402

from _scenarios import load_seeds  # noqa: E402  (tools/, beside this script)

SCHEMES = ("sequential", "parallel", "ripple")


def rmse_at(summary: dict, iter_ms: float) -> float:
    """Translation RMSE of a run after ``iter_ms`` of iteration-phase virtual time (its last round
    record not after it; LTI's time differs a little between runs, so it is taken off)."""
    lti = summary["lti_virtual_time_ms"]
    rows = [r for r in summary["per_round"] if r["virtual_time_ms"] - lti <= iter_ms]
    return (rows[-1] if rows else summary["per_round"][0])["rmse_t_m"]


def time_split(rec) -> tuple[int, float, float]:
    """Iteration phases of a run (iterate and sync phases), and their summed compute and air
    time (ms): the two parts of the virtual clock whose balance decides the time orderings."""
    ph = [e for e in rec.events if e["ev"] == "phase" and e["kind"] not in LTI_KINDS]
    return len(ph), sum(e["compute_ms"] for e in ph), sum(e["air_ms"] for e in ph)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--repeat", type=int, default=1,
                    help="run each PBM scheme this many times and take the median virtual time "
                         "(for time.compute=measured: states, packets and modelled times repeat "
                         "exactly, measured CPU times do not)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario override, as for uavrel sim (repeatable)")
    a = ap.parse_args()
    scenarios = load_seeds(a.scenario, a.seeds, a.overrides)
    print("seed  cent t/R (m/deg)   RIPPLE-PBM x cent t/R   PBM | NBM | NBM@PBM-stop t (m): "
          "seq / par / ripple        RIPPLE/par  RIPPLE/seq  (paper: /par  /seq)   pk/UAV RIPPLE par")
    rows = []
    for seed in a.seeds:
        exp = Experiment(scenarios[seed])
        _, c = exp.run(Config("centralized", "pbm"))
        runs = {(s, m): exp.run(Config(s, m)) for s in SCHEMES for m in ("nbm", "pbm")}
        r = {k: v[1] for k, v in runs.items()}
        rp = r["ripple", "pbm"]
        again = {s: [exp.run(Config(s, "pbm"))[1] for _ in range(a.repeat - 1)] for s in SCHEMES}
        vt = {s: float(np.median([x["iteration_virtual_time_ms"] for x in [r[s, "pbm"], *again[s]]]))
              for s in SCHEMES}
        vt_paper = {s: float(np.median([x["iteration_virtual_time_paper_ms"] for x in [r[s, "pbm"], *again[s]]]))
                    for s in SCHEMES}
        pk = {s: r[s, "pbm"]["packets"]["iteration_per_uav_mean"] for s in SCHEMES}
        pbm = {s: r[s, "pbm"]["rmse_t_m"] for s in SCHEMES}
        nbm = {s: r[s, "nbm"]["rmse_t_m"] for s in SCHEMES}
        same_t = {s: rmse_at(r[s, "nbm"], vt[s]) for s in SCHEMES}
        row = dict(xt=rp["rmse_t_m"] / c["rmse_t_m"], xr=rp["rmse_r_deg"] / c["rmse_r_deg"],
                   rpar=vt["ripple"] / vt["parallel"], rseq=vt["ripple"] / vt["sequential"],
                   ppar=vt_paper["ripple"] / vt_paper["parallel"], pseq=vt_paper["ripple"] / vt_paper["sequential"],
                   pkr=pk["ripple"], pkp=pk["parallel"], **{f"p_{s}": pbm[s] for s in SCHEMES},
                   **{f"n_{s}": nbm[s] for s in SCHEMES}, **{f"e_{s}": same_t[s] for s in SCHEMES})
        rows.append(row)
        tri = "  ".join(f"{pbm[s]:.3f}|{nbm[s]:.3f}|{same_t[s]:.3f}" for s in SCHEMES)
        print(f"{seed:4d}  {c['rmse_t_m']:6.3f} / {c['rmse_r_deg']:5.3f}      {row['xt']:5.2f} / {row['xr']:4.2f}"
              f"          {tri}   {row['rpar']:9.2f}  {row['rseq']:10.2f}  {row['ppar']:12.2f} {row['pseq']:5.2f}"
              f"   {pk['ripple']:6.2f} {pk['parallel']:5.2f}",
              flush=True)
        parts, air_ms = [], {}
        for s in SCHEMES:
            n, comp, air_ms[s] = time_split(runs[s, "pbm"][0])
            parts.append(f"{s} {n} phases / {r[s, 'pbm']['rounds']} rounds, compute {comp:.0f} + air {air_ms[s]:.0f} ms")
        split = ";  ".join(parts)
        # The same runs with compute taken off the clock (states do not depend on it): what the
        # ratio would be on an infinitely fast onboard computer, where only TDMA slots and latency count.
        row["rpar_air"] = air_ms["ripple"] / air_ms["parallel"]
        print(f"      PBM {split};  air-only RIPPLE/par {row['rpar_air']:.2f};  "
              f"determined {rp['n_determined']} of {rp['n_uavs']} UAVs", flush=True)
    if len(rows) > 1:
        m = {k: float(np.mean([row[k] for row in rows])) for k in rows[0]}
        tri = "  ".join(f"{m[f'p_{s}']:.3f}|{m[f'n_{s}']:.3f}|{m[f'e_{s}']:.3f}" for s in SCHEMES)
        print(f"mean                      {m['xt']:5.2f} / {m['xr']:4.2f}          {tri}   {m['rpar']:9.2f}"
              f"  {m['rseq']:10.2f}  {m['ppar']:12.2f} {m['pseq']:5.2f}   {m['pkr']:6.2f} {m['pkp']:5.2f}"
              f"   (air-only RIPPLE/par {m['rpar_air']:.2f})")
        below = ", ".join(f"{s} {sum(row[f'p_{s}'] < row[f'n_{s}'] for row in rows)}" for s in SCHEMES)
        print(f"seeds (of {len(rows)}) on which PBM's translation RMSE is below NBM's: {below}; "
              f"RIPPLE/par <= 1.2 on {sum(row['rpar'] <= 1.2 for row in rows)}, "
              f"RIPPLE/seq <= 0.3 on {sum(row['rseq'] <= 0.3 for row in rows)}; under the paper's accounting "
              f"RIPPLE/par <= 1.2 on {sum(row['ppar'] <= 1.2 for row in rows)}, "
              f"RIPPLE/seq <= 0.3 on {sum(row['pseq'] <= 0.3 for row in rows)}")


if __name__ == "__main__":
    main()
