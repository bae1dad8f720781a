"""The 2018 paper's section VII experiments (Wang et al., JSAC 2018): Fig. 7, Tables III-IV, Fig. 10.

Named ``jsac18-<the paper's table or figure number>`` so they cannot clash with the 2023
paper's ``table1``...``fig14``:

- ``jsac18-fig7``: static error against R and its CDF at R = 40 and 50 m (50 nodes in
  300 x 100 x 100 m; the paper's Fig. 7 holds both);
- ``jsac18-table3`` / ``jsac18-table4``: tracking error over all 100 slots / slots 50-100;
- ``jsac18-fig10``: tracking error over the slots (the paper's Fig. 10; Fig. 9 is its Unity
  scene, Fig. 8 its snapshots).

The trials come from :mod:`uavrel.paper.jsac18_runs` (cached one each); this module only turns
them into markdown (ours as mean ± sample std over the runs, the paper's figure beside it) and
PNGs. Every table shows the published algorithms under their plain names and our additions
under labelled names beside them (:data:`uavrel.formation.bench.VARIANTS`), and states the
regime and whether the filters were given the controls.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from uavrel.formation.bench import (PAPER_BASELINES, REFINED_BASELINES, VARIANTS, StaticSettings,
                                    TrackingSettings, filter_noise)
from uavrel.formation.generate import ExpandingConfig
from uavrel.formation.paper_values import TABLE3, TABLE4, improvement_from_errors
from uavrel.formation.regime import load_regime
from uavrel.paper.cache import ResultCache
from uavrel.paper.jsac18_runs import EventFn, Trial, code_hash, execute, static_trials, tracking_trials

DASH = "—"
PREFIX = "jsac18-"
#: name -> (title, kind, has a PNG)
EXPERIMENTS: dict[str, tuple[str, str, bool]] = {
    "jsac18-fig7": ("2018 paper, Fig. 7: static error against the ranging radius, and its CDF", "static", True),
    "jsac18-table3": ("2018 paper, Table III: tracking error over all 100 slots", "tracking", False),
    "jsac18-table4": ("2018 paper, Table IV: tracking error over slots 50-100", "tracking", False),
    "jsac18-fig10": ("2018 paper, Fig. 10: tracking error over the slots", "tracking", True),
}
STATIC_PUBLISHED = ("wcs", "arap", "sdp", "ekf")
STATIC_REFINED = ("wcs+smacof", "arap+smacof", "sdp+smacof")
TRACK_PUBLISHED = ("wckf", "arap", "ekf", "sdp")
TRACK_REFINED = ("wckf+refined", "arap+smacof", "ekf+smacof", "sdp+smacof")
LABEL = {"wcs": "WCS", "arap": "ARAP", "sdp": "SDP", "ekf": "EKF", "wckf": "WCKF",
         "wcs+smacof": "WCS+SMACOF", "arap+smacof": "ARAP+SMACOF", "sdp+smacof": "SDP+SMACOF",
         "ekf+smacof": "EKF+SMACOF", "wckf+refined": "WCKF+refined", "iekf": "IEKF"}


class Jsac18Error(ValueError):
    """Input the 2018 experiments cannot run on (one line)."""


@dataclass(frozen=True)
class Jsac18Options:
    runs: int = 30                                   # the paper's 30 (tracking); topologies (static)
    regime: str = "expanding"                        # a scenarios/formation name or a path
    controls: bool = False
    settings: tuple[tuple[float, float], ...] = ((55, 1), (55, 5), (45, 1), (45, 5))
    radii: tuple[float, ...] = (40, 45, 50, 55, 60, 65, 70, 75)
    sigmas: tuple[float, ...] = (1, 2, 5)
    slots: int | None = None                         # reduce the regime's slots (CI)
    uavs: int | None = None                          # reduce the regime's UAVs (CI)
    nodes: int = 50                                  # static nodes (the paper's 50)
    seed: int = 2018
    workers: int = 1
    cached_only: bool = False                        # tabulate what the cache holds, run nothing


@dataclass
class Jsac18Result:
    """What :func:`uavrel.paper.update_docs` and the CLI need (duck-typed like PaperResult)."""
    experiment: str
    markdown: str
    runs: int
    cached: int
    command: str
    figure: Path | None = None
    data: dict = field(default_factory=dict, repr=False)


def command_line(experiment: str, o: Jsac18Options) -> str:
    d = Jsac18Options()
    parts = [f"uavrel paper {experiment}", f"--runs {o.runs}"]
    if EXPERIMENTS[experiment][1] == "static":
        if o.radii != d.radii:
            parts.append("--radii " + ",".join(f"{r:g}" for r in o.radii))
        if o.sigmas != d.sigmas:
            parts.append("--sigmas " + ",".join(f"{s:g}" for s in o.sigmas))
        if o.nodes != d.nodes:
            parts.append(f"--nodes {o.nodes}")
    else:
        parts.append(f"--regime {o.regime}")
        parts.append("--controls" if o.controls else "--no-controls")
        if o.settings != d.settings:
            parts.append("--settings " + ",".join(f"{R:g}:{s:g}" for R, s in o.settings))
        if o.slots is not None:
            parts.append(f"--slots {o.slots}")
        if o.uavs is not None:
            parts.append(f"--uavs {o.uavs}")
    if o.seed != d.seed:
        parts.append(f"--seed {o.seed}")
    return " ".join(parts)


def check_options(experiment: str, o: Jsac18Options) -> None:
    if experiment not in EXPERIMENTS:
        raise Jsac18Error(f"unknown experiment {experiment!r}; choose from {', '.join(EXPERIMENTS)}")
    if o.runs < 1:
        raise Jsac18Error("--runs must be at least 1")
    if o.nodes < 5:
        raise Jsac18Error("--nodes must be at least 5")
    if o.slots is not None and o.slots < 2:
        raise Jsac18Error("--slots must be at least 2")
    if o.uavs is not None and o.uavs < 5:
        raise Jsac18Error("--uavs must be at least 5")
    for what, vals in (("--radii", o.radii), ("--sigmas", o.sigmas),
                       ("--settings", [v for p in o.settings for v in p])):
        if not vals or any(not (v > 0) for v in vals):
            raise Jsac18Error(f"{what} must be positive numbers")


def _static_settings(o: Jsac18Options) -> StaticSettings:
    return StaticSettings(n=o.nodes, radii_m=tuple(o.radii), sigmas_m=tuple(o.sigmas),
                          topologies=o.runs, seed=o.seed)


def _tracking_settings(o: Jsac18Options) -> TrackingSettings:
    try:
        motion = load_regime(o.regime)
    except ValueError as exc:
        raise Jsac18Error(str(exc)) from None
    if o.slots is not None:
        motion = replace(motion, slots=o.slots)
    if o.uavs is not None:
        motion = replace(motion, n=o.uavs)
    return TrackingSettings(settings=tuple(o.settings), runs=o.runs, motion=motion, seed=o.seed,
                            controls=o.controls)


def run(experiment: str, o: Jsac18Options = Jsac18Options(), out: Path = Path("runs/paper"),
        events: EventFn | None = None) -> Jsac18Result:
    """Run (or read from ``out/cache``) the trials ``experiment`` needs and build its section."""
    check_options(experiment, o)
    title, kind, has_png = EXPERIMENTS[experiment]
    s = _static_settings(o) if kind == "static" else _tracking_settings(o)
    trials = static_trials(s) if kind == "static" else tracking_trials(s)
    cache = ResultCache(out)
    results = execute(trials, cache, o.workers, events, compute=not o.cached_only)
    png = Path(out) / f"{experiment}.png" if has_png else None
    if png is not None:
        png.parent.mkdir(parents=True, exist_ok=True)
    if experiment == "jsac18-fig7":
        body = fig7(results, s, png)
    elif experiment == "jsac18-fig10":
        body = fig10(results, s, png)
    else:
        body = tracking_table(results, s, 3 if experiment == "jsac18-table3" else 4)
    cmd = command_line(experiment, o)
    partial = ""
    if len(results) < len(trials):
        partial = (f"**Partial: {len(results)} of the command's {len(trials)} trials** were in the cache "
                   f"(`--cached-only`); the counts per setting are in the tables. ")
    md = (f"## {title}\n\n```\n{cmd}\n```\n\n{partial}Ours: mean ± sample std over the "
          f"{'topologies' if kind == 'static' else 'runs'} (each run's own mean first); "
          f"seed {o.seed}; formation code {code_hash()[:12]}.\n\n{body}\n")
    return Jsac18Result(experiment, md, len(results), cache.hits, cmd, png,
                        {"trials": [{"key": t.key, **t.inputs()} for t in trials if t in results]})


# ---------------------------------------------------------------- formatting

def _pm(vals, nd: int = 2) -> str:
    v = [float(x) for x in vals if x is not None and not math.isnan(x)]
    if not v:
        return DASH
    m = sum(v) / len(v)
    if len(v) == 1:
        return f"{m:.{nd}f}"
    sd = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))
    return f"{m:.{nd}f} ± {sd:.{nd}f}"


def _pct(x: float) -> str:
    return DASH if x is None or math.isnan(x) else f"{x:+.1f} %"


def _table(header: list[str], rows: list[list[str]], left: int = 1) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---" if k < left else "---:" for k in range(len(header))) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _legend(methods) -> str:
    return "\n".join(f"- **{LABEL.get(m, m)}**: {VARIANTS[m]}" for m in methods if m in VARIANTS)


def improvement(ours: float, base: float) -> float:
    """100 (base - ours) / base: the paper's improvement of WCKF over a baseline."""
    return 100.0 * (base - ours) / base if base > 0 else float("nan")


def _by_setting(results: dict[Trial, dict], kind: str) -> dict[tuple[float, float], list[dict]]:
    out: dict[tuple[float, float], list[dict]] = {}
    for t, r in sorted(results.items(), key=lambda kv: kv[0].index):
        if t.kind == kind:
            out.setdefault((t.R, t.sigma), []).append(r)
    return out


def _regime_line(s: TrackingSettings) -> str:
    m = s.motion
    sa, gain, sac = filter_noise(m)
    if isinstance(m, ExpandingConfig):
        what = (f"expanding swarm (scenarios/formation/jsac18-expanding.yaml): {m.n} UAVs from a "
                f"{m.start_cube_m:g} m cube in a {m.cube_m:g} m cube, a new random velocity each slot "
                f"(speed {m.min_speed_mps:g}-{m.max_speed_mps:g} m/s), dt = {m.dt_s:g} s, {m.slots} slots")
    else:
        what = (f"fast wall-bounded swarm (scenarios/formation/jsac18-fast.yaml): {m.n} UAVs, "
                f"{m.cube_m:g} m cube, up to {m.max_speed_mps:g} m/s, dt = {m.dt_s:g} s, {m.slots} slots")
    ctl = ("**controls: on** (each UAV's commanded acceleration enters eq. 12's B u; "
           f"process noise {sac:g} m/s² once applied)") if s.controls else \
        "**controls: off** (eq. 12 without B u; the paper does not say whether its filters had them)"
    return f"Regime: {what}. Filters: white acceleration {sa:.3g} m/s² per axis ({gain} gain); {ctl}."


# ---------------------------------------------------------------- Tables III and IV

def tracking_rows(results: dict[Trial, dict], s: TrackingSettings, table: int) -> list[dict]:
    """Per setting: every method's per-run mean error over the table's slots, and the improvements."""
    lo = 0 if table == 3 else 50
    rows = []
    for (R, sg), recs in _by_setting(results, "tracking").items():
        methods = [m for m in s.methods if all(m in r["per_slot"] for r in recs)]
        per_run = {m: [float(np.mean(r["per_slot"][m][lo:])) if len(r["per_slot"][m]) > lo else float("nan")
                       for r in recs] for m in methods}
        mean = {m: float(np.nanmean(v)) if not all(math.isnan(x) for x in v) else float("nan")
                for m, v in per_run.items()}
        pub = [m for m in PAPER_BASELINES if m in mean]
        ref = [m for m in REFINED_BASELINES if m in mean]
        best_pub = min(pub, key=lambda m: mean[m]) if pub else None
        best_ref = min(ref, key=lambda m: mean[m]) if ref else None
        row = {"R": R, "sigma": sg, "runs": len(recs), "per_run": per_run, "mean": mean,
               "best_published": best_pub, "best_refined": best_ref,
               "degree": [float(np.mean([r["mean_degree"][k] for r in recs]))
                          for k in (0, len(recs[0]["mean_degree"]) // 2, -1)]}
        for w in ("wckf", "wckf+refined"):
            if w in mean and best_pub:
                row[f"{w} vs published"] = improvement(mean[w], mean[best_pub])
            if w in mean and best_ref:
                row[f"{w} vs refined"] = improvement(mean[w], mean[best_ref])
        rows.append(row)
    return rows


def tracking_table(results: dict[Trial, dict], s: TrackingSettings, table: int) -> str:
    rows = tracking_rows(results, s, table)
    paper = TABLE3 if table == 3 else TABLE4
    slots = "all slots" if table == 3 else "slots 50-100"
    h1 = ["setting", "runs"] + [LABEL[m] for m in TRACK_PUBLISHED] + \
         ["WCKF vs best", "paper WCKF / ARAP / EKF / SDP", "paper % printed", "paper % from its errors"]
    r1 = []
    for r in rows:
        p = paper.get((int(r["R"]), int(r["sigma"])))
        r1.append([f"R = {r['R']:g} m, σ = {r['sigma']:g} m", r["runs"]]
                  + [_pm(r["per_run"][m]) if m in r["per_run"] else DASH for m in TRACK_PUBLISHED]
                  + [f"{_pct(r.get('wckf vs published'))} ({LABEL.get(r['best_published'], DASH)})",
                     DASH if p is None else f"{p['wckf']:g} / {p['arap']:g} / {p['ekf']:g} / {p['sdp']:g}",
                     DASH if p is None else f"{p['pct']:g} %",
                     DASH if p is None else f"{improvement_from_errors(p):.1f} %"])
    h2 = ["setting"] + [LABEL[m] for m in TRACK_REFINED] + \
         ["WCKF vs best published", "WCKF+refined vs best published", "WCKF vs best refined",
          "WCKF+refined vs best refined"]
    r2 = []
    for r in rows:
        r2.append([f"R = {r['R']:g} m, σ = {r['sigma']:g} m"]
                  + [_pm(r["per_run"][m]) if m in r["per_run"] else DASH for m in TRACK_REFINED]
                  + [_pct(r.get(k)) for k in ("wckf vs published", "wckf+refined vs published",
                                              "wckf vs refined", "wckf+refined vs refined")])
    deg = "; ".join(f"R = {r['R']:g} m: {r['degree'][0]:.1f} / {r['degree'][1]:.1f} / {r['degree'][2]:.1f}"
                    for r in rows if r["sigma"] == min(x["sigma"] for x in rows if x["R"] == r["R"]))
    note = ("The paper's Table III prints 32.5 % at R = 55 m, σ = 5 m, but its own errors (ARAP 2.87 m, "
            "WCKF 1.79 m) give 37.6 %; both are shown. " if table == 3 else "")
    return (f"{_regime_line(s)}\n\nMean node error (m) over {slots} after the best O(3) alignment per slot, "
            f"over the largest connected component. Improvement = 100 (best baseline − WCKF) / best "
            f"baseline, as the paper computes it. {note}Mean degree at the first / middle / last slot: {deg}.\n\n"
            f"Published algorithms (the paper's comparison):\n\n{_table(h1, r1, 1)}\n\n"
            f"Our refinements beside them (how much of the margin each takes away):\n\n{_table(h2, r2, 1)}\n\n"
            f"{_legend(TRACK_PUBLISHED + TRACK_REFINED)}\n")


# ---------------------------------------------------------------- Fig. 10

def fig10(results: dict[Trial, dict], s: TrackingSettings, png: Path | None) -> str:
    by = _by_setting(results, "tracking")
    methods = [m for m in TRACK_PUBLISHED + TRACK_REFINED if m in s.methods]
    marks = sorted({0, s.motion.slots // 4, s.motion.slots // 2, 3 * s.motion.slots // 4, s.motion.slots - 1})
    rows = []
    curves = {}
    for (R, sg), recs in by.items():
        cur = {m: np.mean([r["per_slot"][m] for r in recs], axis=0) for m in methods}
        curves[(R, sg)] = (cur, len(recs), np.mean([r["mean_degree"] for r in recs], axis=0))
        for m in methods:
            rows.append([f"R = {R:g} m, σ = {sg:g} m", LABEL[m]] + [f"{cur[m][k]:.2f}" for k in marks])
    if png is not None and curves:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, len(curves), figsize=(4.6 * len(curves), 4.0), squeeze=False)
        for ax, ((R, sg), (cur, n, deg)) in zip(axes[0], curves.items()):
            for k, m in enumerate(TRACK_PUBLISHED):
                if m in cur:
                    ax.plot(cur[m], color=f"C{k}", label=LABEL[m])
            for k, m in enumerate(TRACK_REFINED):
                if m in cur:
                    ax.plot(cur[m], color=f"C{k}", ls="--", lw=1, label=LABEL[m])
            ax.set_title(f"R = {R:g} m, σ = {sg:g} m ({n} run{'s' * (n > 1)})")
            ax.set_xlabel(f"time slot (dt = {s.motion.dt_s:g} s)")
            ax.set_ylabel("mean node error (m)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
            ax2 = ax.twinx()
            ax2.plot(deg, color="grey", lw=0.8, alpha=0.6)
            ax2.set_ylabel("mean degree (grey)")
        fig.suptitle("Tracking error over the slots: solid = as published, dashed = our refinement")
        fig.tight_layout()
        fig.savefig(png, dpi=110)
        plt.close(fig)
    head = ["setting", "method"] + [f"slot {k}" for k in marks]
    return (f"{_regime_line(s)}\n\nMean node error (m) at selected slots, mean over the runs"
            + (f"; the PNG shows every slot (`{png.name}`)" if png is not None else "") + ".\n\n"
            f"{_table(head, rows, 2)}\n\n{_legend(methods)}\n")


# ---------------------------------------------------------------- Fig. 7

def fig7(results: dict[Trial, dict], s: StaticSettings, png: Path | None) -> str:
    by = _by_setting(results, "static")
    methods = [m for m in STATIC_PUBLISHED + STATIC_REFINED if m in s.methods]
    head = ["R (m)", "σ (m)", "topologies", "mean degree"] + [LABEL[m] for m in methods] + \
           ["WCS lowest (published)", "WCS lowest (refined too)"]
    rows, lowest, everywhere, winners = [], [], [], Counter()
    for (R, sg), recs in sorted(by.items()):
        per_topo = {m: [float(np.mean(r["errors"][m])) for r in recs] for m in methods}
        mean = {m: float(np.mean(v)) for m, v in per_topo.items()}
        pub = [m for m in ("arap", "sdp", "ekf") if m in mean]
        ref = pub + [m for m in ("arap+smacof", "sdp+smacof") if m in mean]
        ok_pub = "wcs" in mean and all(mean["wcs"] < mean[m] for m in pub)
        ok_ref = "wcs" in mean and all(mean["wcs"] < mean[m] for m in ref)
        if R in (40, 50):
            lowest.append(ok_pub)
        everywhere.append(ok_pub)
        if "wcs" in mean and not ok_pub:
            winners[LABEL[min(pub, key=mean.get)]] += 1
        rows.append([f"{R:g}", f"{sg:g}", len(recs), f"{np.mean([r['mean_degree'] for r in recs]):.1f}"]
                    + [_pm(per_topo[m]) for m in methods] + ["yes" if ok_pub else "NO", "yes" if ok_ref else "no"])
    if png is not None and by:
        _fig7_png(by, s, methods, png)
    inacc = sum(r.get("sdp_status") == "optimal_inaccurate" for r in results.values())
    failed = sum(r.get("sdp_status") == "solver_error" for r in results.values())
    others = ", ".join(f"{k} in {v}" for k, v in sorted(winners.items()))
    summary = (f"WCS below ARAP, SDP and EKF (as published) in {sum(lowest)} of {len(lowest)} settings at "
               f"R = 40 and 50 m" + (f"; over every radius run, in {sum(everywhere)} of {len(everywhere)}"
                                    + (f" (lowest instead: {others})" if others else "")
                                    if len(everywhere) > len(lowest) else "")
               + ". The paper gives Fig. 7 as plots only (no values to set beside ours); it "
               "reports WCS best in every setting, from 200 topologies per setting.\n\n" if lowest else "")
    return (f"{s.n} nodes uniform in {' x '.join(f'{b:g}' for b in s.box_m)} m; ranges within R with "
            f"N(0, σ²) noise. Mean node error (m) over the largest connected component after the best "
            f"O(3) alignment (the paper's metric; most nodes at R ≤ 50 m are not uniquely localisable, "
            f"so this measures how each method places them). SDP solves reported optimal_inaccurate "
            f"(sdp.py): {inacc} of {len(results)}; failed, MDS-MAP's placement scored instead (sdp.py): {failed}."
            f"\n\n{summary}{_table(head, rows, 2)}\n\n{_legend(methods)}\n")


def _fig7_png(by, s: StaticSettings, methods, png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    sig = list(s.sigmas_m)
    fig, axes = plt.subplots(len(sig), 3, figsize=(13, 3.3 * len(sig)), squeeze=False)
    colour = {m: f"C{k}" for k, m in enumerate(STATIC_PUBLISHED)}
    colour.update({m: colour[m.split("+")[0]] for m in STATIC_REFINED})
    for i, sg in enumerate(sig):
        for j, R in enumerate((40, 50)):
            ax = axes[i][j]
            if (R, sg) not in by:
                ax.set_visible(False)
                continue
            for m in methods:
                e = np.sort(np.concatenate([by[(R, sg)][k]["errors"][m] for k in range(len(by[(R, sg)]))]))
                ax.plot(e, np.arange(1, len(e) + 1) / len(e), color=colour[m],
                        ls="--" if "+" in m else "-", lw=1 if "+" in m else 1.6, label=LABEL[m])
            ax.set_title(f"CDF, R = {R} m, σ = {sg:g} m")
            ax.set_xlabel("node error (m)")
            ax.set_ylabel("fraction of nodes")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        ax = axes[i][2]
        rs = sorted(R for (R, x) in by if x == sg)
        for m in methods:
            ax.plot(rs, [np.mean([np.mean(r["errors"][m]) for r in by[(R, sg)]]) for R in rs], marker="o",
                    color=colour[m], ls="--" if "+" in m else "-", label=LABEL[m])
        ax.set_title(f"mean error against R, σ = {sg:g} m")
        ax.set_xlabel("ranging radius R (m)")
        ax.set_ylabel("mean node error (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Static localisation (solid = as published, dashed = our refinement)")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def write_outputs(res: Jsac18Result, out: Path) -> list[Path]:
    import json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    md = out / f"{res.experiment}.md"
    md.write_text(res.markdown)
    data = out / f"{res.experiment}.json"
    data.write_text(json.dumps({"command": res.command, **res.data}, indent=1))
    return [md, data] + ([res.figure] if res.figure is not None and res.figure.exists() else [])
