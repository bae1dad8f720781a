"""DGS and ASAPP on g2o benchmarks split into robots, against the SE-Sync optimum f*.

For every file and robot count: the centralized optimum (chordal start + LM), the centralized
two-stage estimate, DGS at the reference defaults (eta 0.1, unit weights) and with the
objective's weights, DGS with eta -> 0 (1e-9) against the two-stage estimate it approximates, and
ASAPP (step 5e-4, 1000 Hz, from DGS capped at 50 + 50 sweeps) for ``--duration`` seconds of
virtual time. Every figure repeats from the file and ``--seed``.

    python tools/bench_baselines.py                                   # smallGrid3D, garage, sphere; 5 and 10
    python tools/bench_baselines.py --files smallGrid3D.g2o --robots 5 --json-out /tmp/b.json
    python tools/bench_baselines.py --scenarios 5 10 20 --seeds 1 2 3 4   # the paper scenarios (below)

``--dsor G ...`` adds the over-relaxed variant DSOR (relaxation G, Choudhary et al. 2017's SOR;
not the published default, which is G = 1) with eta -> 0, for both weights, against the same
two-stage estimate; ``--only dsor`` keeps just those runs (and the centralized optimum).

``--fast-forward`` computes the eta -> 0 runs' stationary sweeps (once no robot's kept rows change)
by powers of the sweep's map of the separator values' error (``linear_gs.StationaryMap``): the
same algorithm, sweep counts, packets and states up to rounding, in minutes where the explicit
sweeps of parking-garage would take days. The stop is still decided by explicit sweeps.
``--tight-eta E`` sets those runs' threshold (default 1e-9; 0 leaves only the cap, DGS as eta -> 0).

    python tools/bench_baselines.py --only eta1e-9 --tight-sweeps 100000000000 --fast-forward

``--scenarios N ...`` instead runs ``scenarios/paper-N.yaml`` for each seed (``uavrel sim`` on one set
of measurements per seed): PBM+RIPPLE, DGS, ASAPP (paper step), ASAPP with the Lipschitz-capped
step, and ASAPP, DGS and RIPPLE again with 10 % packet loss (``network.loss=0.1``, which also
drops LTI's packets); it prints mean ± std over the seeds of the RMSE over all UAVs, the
iteration virtual time and the iteration packets per UAV, beside the paper's Table II.

f*: SE-Sync IJRR 2019 Tables 1-2 (four digits); smallGrid3D has no published optimum, so our
centralized value stands in for it (marked ``ours``).
"""

from __future__ import annotations

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads(force=True)

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

from uavrel.baselines.asapp import AsappParams  # noqa: E402
from uavrel.baselines.dgs import DgsParams, two_stage  # noqa: E402
from uavrel.baselines.linear_gs import GsParams  # noqa: E402
from uavrel.baselines.pgo import run_pgo  # noqa: E402
from uavrel.baselines.posegraph import from_g2o, sesync_cost  # noqa: E402
from uavrel.graph.g2o import read_g2o  # noqa: E402

DATA = Path("/work/shared/data/g2o")
F_STAR = {"sphere2500.g2o": 1.687e3, "parking-garage.g2o": 1.263e0, "torus3D.g2o": 2.423e4, "cubicle.g2o": 7.171e2}
TIGHT = GsParams(eta=1e-9, max_sweeps=5000)


def scenarios_mode(sizes: list[int], seeds: list[int], json_out: Path | None, losses: tuple[float, ...] = (0.0, 0.1)) -> None:
    import statistics

    from uavrel.experiment import Config, Experiment
    from uavrel.paper.values import TABLE2
    from uavrel.scenario import load_scenario

    configs = [("ripple", Config("ripple", "pbm"), 0.0), ("dgs", Config("dgs", "pbm"), 0.0),
               ("asapp", Config("asapp", "pbm"), 0.0), ("asapp-lipschitz", Config("asapp", "pbm", "lipschitz"), 0.0),
               ("ripple loss0.1", Config("ripple", "pbm"), 0.1), ("dgs loss0.1", Config("dgs", "pbm"), 0.1),
               ("asapp loss0.1", Config("asapp", "pbm"), 0.1),
               ("asapp-lipschitz loss0.1", Config("asapp", "pbm", "lipschitz"), 0.1)]
    rows = []
    for n in sizes:
        per: dict[str, list[dict]] = {}
        for sd in seeds:
            for loss in losses:
                s = load_scenario(Path("scenarios") / f"paper-{n}.yaml", [f"seed={sd}", f"network.loss={loss}"])
                exp = Experiment(s)
                for label, cfg, lo in configs:
                    if lo != loss:
                        continue
                    w0 = time.perf_counter()
                    _, summ = exp.run(cfg)
                    r = {"size": n, "seed": sd, "run": label, "rmse_t_m": summ["rmse_all"]["rmse_t_m"],
                         "rmse_r_deg": summ["rmse_all"]["rmse_r_deg"],
                         "iteration_ms": summ["iteration_virtual_time_ms"],
                         "packets_per_uav": summ["packets"]["iteration_per_uav_mean"],
                         "converged": summ["converged"], "wall_s": time.perf_counter() - w0}
                    per.setdefault(label, []).append(r)
                    rows.append(r)
                    print(f"paper-{n} seed {sd} {label:24} tE {r['rmse_t_m']:.3f} m  RE {r['rmse_r_deg']:.2f} deg  "
                          f"iter {r['iteration_ms']:.1f} ms  pkt/UAV {r['packets_per_uav']:.1f}  "
                          f"wall {r['wall_s']:.1f} s", flush=True)

        def pm(label: str, key: str, nd: int) -> str:
            v = [r[key] for r in per.get(label, [])]
            if not v:
                return "-"
            return f"{statistics.fmean(v):.{nd}f}" + (f" ± {statistics.stdev(v):.{nd}f}" if len(v) > 1 else "")

        print(f"\npaper-{n}, seeds {seeds}: mean ± std (paper Table II: tE m / RE deg / time ms)")
        for label, _, lo in configs:
            if lo not in losses:
                continue
            key = label.split()[0].split("-")[0]
            p = TABLE2.get(n, {}).get(key)
            paper = f"{p[0]:g} / {p[1]:g} / {p[2]:g}" if p and " " not in label and "-" not in label else ""
            print(f"  {label:24} tE {pm(label, 'rmse_t_m', 3):>15} m  RE {pm(label, 'rmse_r_deg', 2):>13} deg  "
                  f"iter {pm(label, 'iteration_ms', 1):>16} ms  pkt/UAV {pm(label, 'packets_per_uav', 1):>14}   {paper}")
        print(flush=True)
    if json_out:
        json_out.write_text(json.dumps(rows, indent=1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", nargs="+", default=["smallGrid3D.g2o", "parking-garage.g2o", "sphere2500.g2o"])
    ap.add_argument("--robots", nargs="+", type=int, default=[5, 10])
    ap.add_argument("--duration", type=float, default=5.0, help="ASAPP virtual seconds")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-tight", action="store_true", help="skip the eta -> 0 DGS runs")
    ap.add_argument("--tight-sweeps", type=int, default=TIGHT.max_sweeps,
                    help="sweeps per stage at most in the eta -> 0 DGS runs (their check against the "
                         "two-stage estimate; the stages converge slowly, BASELINES.md)")
    ap.add_argument("--tight-eta", type=float, default=TIGHT.eta,
                    help="the eta -> 0 DGS runs' threshold (labelled eta<value>)")
    ap.add_argument("--fast-forward", action="store_true",
                    help="in the eta -> 0 DGS runs, compute the stationary sweeps by powers of their map "
                         "(linear_gs.StationaryMap; the same sweeps, states and packets up to rounding)")
    ap.add_argument("--dsor", nargs="*", type=float, default=[],
                    help="also the over-relaxed variant DSOR with these relaxations, eta -> 0 (labelled dsorG)")
    ap.add_argument("--only", nargs="*", default=[], help="only the runs whose label contains one of these "
                    "(the centralized optimum always runs)")
    ap.add_argument("--json-out", type=Path)
    ap.add_argument("--scenarios", nargs="+", type=int, help="paper scenario sizes instead of g2o files")
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3, 4], help="with --scenarios")
    ap.add_argument("--lossless-only", action="store_true", help="with --scenarios: skip the 10 %% loss runs")
    a = ap.parse_args()
    tag = "eta" + (f"{a.tight_eta:.0e}".replace("e-0", "e-") if a.tight_eta else "0")   # eta1e-9: the runs' label
    if a.scenarios:
        scenarios_mode(a.scenarios, a.seeds, a.json_out, (0.0,) if a.lossless_only else (0.0, 0.1))
        return
    rows = []
    print(f"{'file':20} {'K':>3} {'run':24} {'f':>12} {'f/f*-1':>9} {'iter':>6} {'pkt/robot':>10} {'virt ms':>10} {'wall s':>7}")
    for name in a.files:
        pg = from_g2o(read_g2o(DATA / name))
        cent = None
        for k in a.robots:
            runs = [("centralized", "centralized", {}) if cent is None else None,
                    ("dgs", "dgs unit eta0.1", {}),
                    ("dgs", "dgs information eta0.1", {"dgs": DgsParams(weights="information")}),
                    ("asapp", f"asapp unit-init {a.duration:g}s", {"asapp": AsappParams(duration_s=a.duration, seed=a.seed)})]
            if not a.no_tight:
                tight = replace(TIGHT, eta=a.tight_eta, max_sweeps=a.tight_sweeps, fast_forward=a.fast_forward)
                runs += [("dgs", f"dgs unit {tag}", {"dgs": DgsParams(tight, tight, "unit")}),
                         ("dgs", f"dgs information {tag}", {"dgs": DgsParams(tight, tight, "information")})]
                for g in a.dsor:
                    sor = replace(tight, gamma=g, fast_forward=False)
                    runs += [("dgs", f"dsor{g:g} {w} {tag}", {"dgs": DgsParams(sor, sor, w)}) for w in ("unit", "information")]
            if a.only:
                runs = [r for r in runs if r is not None and (r[0] == "centralized" or any(s in r[1] for s in a.only))]
            for run in filter(None, runs):
                scheme, label, kw = run
                w0 = time.perf_counter()
                r = run_pgo(pg, k, scheme, file=name, **kw)
                wall = time.perf_counter() - w0
                if scheme == "centralized":
                    cent = r.cost
                f_star = F_STAR.get(name, cent)
                row = {"file": name, "robots": k, "run": label, **r.to_dict(), "f_star": f_star,
                       "f_star_source": "SE-Sync" if name in F_STAR else "ours", "wall_s": wall}
                row.pop("file"); row["file"] = name
                if label.endswith(tag):   # DGS and DSOR with eta -> 0 against the estimate they approximate
                    w = "information" if "information" in label else "unit"
                    R2, t2 = two_stage(pg, w)
                    c2 = sesync_cost(pg, R2, t2)
                    row["two_stage_cost"] = c2
                    row["rel_to_two_stage"] = r.cost / c2 - 1
                rows.append(row)
                extra = f"  vs two-stage {row['rel_to_two_stage']:+.2e}" if "rel_to_two_stage" in row else ""
                if scheme == "asapp":
                    extra = f"  init f {r.detail['init_cost']:.6g}, stop {r.detail['stop']}"
                if scheme == "dgs":
                    extra += f"  sweeps {r.detail['rotation_sweeps']}+{r.detail['pose_sweeps']}"
                    floor = [s for s in ("rotation", "pose") if r.detail[f"{s}_at_floor"]]
                    extra += f"  (to the cap: {' and '.join(floor)} change at rounding above eta)" if floor else ""
                print(f"{name:20} {k:>3} {label:24} {r.cost:12.6g} {r.cost / f_star - 1:+9.2%} {r.iterations:>6} "
                      f"{r.packets_per_robot:>10.1f} {r.virtual_time_ms:>10.1f} {wall:>7.1f}{extra}", flush=True)
    if a.json_out:
        for r in rows:
            r.get("detail", {}).pop("history", None)
        a.json_out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
