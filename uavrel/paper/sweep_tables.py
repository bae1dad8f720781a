"""Markdown and PNG of Table III, Fig. 13 and Fig. 14 (:mod:`uavrel.paper.sweeps`): ours as mean ± std over
the seeds, the paper's beside it, and whether the paper's ordering holds on our figures.

``results`` maps (size, seed, "<row>/<config>") to a run's summary.
"""

from __future__ import annotations

from pathlib import Path

from uavrel.paper.sweeps import FIG13_MOTION, fig14_ks
from uavrel.paper.tables import DASH, Results, _get, fmt_paper, fmt_pm, markdown_table, mean_std, with_notes
from uavrel.paper.values import FIG13_CLAIM, FIG14_CLAIM, TABLE3, TABLE3_LABELS

RIPPLE = "ripple-pbm"
TE, RE = "rmse_all.rmse_t_m", "rmse_all.rmse_r_deg"
#: Table III's absent types, each with its two readings' rows (sensor off, edge type absent).
ABSENT = {"no_uwb": ("no_uwb", "no_distance_edges"), "no_detection": ("no_detection", "no_detection_edges"),
          "no_common_view": ("no_common_view", "no_common_view_edges")}


def _vals(results: Results, size: int, seeds: list[int], row: str, config: str, path: str) -> list:
    return [_get(results.get((size, sd, f"{row}/{config}")), path) for sd in seeds]


def _mean(results: Results, size: int, seeds: list[int], row: str, config: str, path: str) -> float | None:
    ms = mean_std(_vals(results, size, seeds, row, config, path))
    return None if ms is None else ms[0]


# ----------------------------------------------------------------------------- Table III
def _worse(results: Results, n: int, seeds: list[int], row: str, config: str) -> tuple[bool | None, bool | None]:
    """(tE worse than the full row, RE worse): means over the seeds; a row that left UAVs without an
    estimate counts as worse in both (its error covers only the UAVs it placed)."""
    full_t, full_r = (_mean(results, n, seeds, "full", config, p) for p in (TE, RE))
    t, r = (_mean(results, n, seeds, row, config, p) for p in (TE, RE))
    est = _mean(results, n, seeds, row, config, "n_initialised")
    if est is not None and est < n:
        return True, True
    if None in (full_t, full_r, t, r):
        return None, None
    return t > full_t, r > full_r


def table3(results: Results, sizes: list[int], seeds: list[int], png: Path | None) -> str:
    header = ["UAVs", "row (paper)", "paper tE (m)", "paper RE (deg)", "sensor off: tE all (m)", "RE all (deg)",
              "estimated / determined / N", "edges absent: tE all (m)", "RE all (deg)", "estimated / determined / N"]
    rows, crows, verdicts = [], [], []
    for n in sizes:
        for key, label in TABLE3_LABELS.items():
            pt, pr = TABLE3[key]
            pair = ("full", "full") if key == "full" else ABSENT[key]
            row, crow = [str(n), label, fmt_paper(pt), fmt_paper(pr)], [str(n), label]
            for r in pair:
                def col(path: str, nd: int, config: str = RIPPLE, r: str = r) -> str:
                    return fmt_pm(_vals(results, n, seeds, r, config, path), nd)

                placed = _mean(results, n, seeds, r, RIPPLE, "n_initialised")
                short = f" (over the {placed:g} placed)" if placed is not None and placed < n else ""
                row += [col(TE, 3) + short, col(RE, 2) + short,
                        f"{col('n_initialised', 1)} / {col('n_determined', 1)} / {n}"]
                crow += [col(TE, 3, "centralized"), col(RE, 2, "centralized")]
            rows.append(row)
            crows.append(crow)
        for reading, k in (("sensor off", 0), ("edges absent", 1)):
            w = {a: _worse(results, n, seeds, rr[k], RIPPLE) for a, rr in ABSENT.items()}
            wt = [TABLE3_LABELS[a] for a, (t, _) in w.items() if t]
            wr = [TABLE3_LABELS[a] for a, (_, r) in w.items() if r]
            verdicts.append(
                f"{n} UAVs, {reading}: worse than the full row in tE on {len(wt)} of 3 rows"
                f"{' (' + ', '.join(wt) + ')' if wt else ''}, in RE on {len(wr)} of 3"
                f"{' (' + ', '.join(wr) + ')' if wr else ''}; the paper's ordering (every row worse in both) "
                f"{'holds' if len(wt) == 3 and len(wr) == 3 else 'does not hold'}.")
    ch = ["UAVs", "row", "sensor off: tE all (m)", "RE all (deg)", "edges absent: tE all (m)", "RE all (deg)"]
    notes = [
        "PBM + RIPPLE (the paper's Table III method) on the Table II scenario; tE / RE: RMSE over every UAV "
        "with an estimate (eqs. 14-15). Estimated: UAVs LTI placed; determined: those the row's measurements "
        "determine at the true poses.",
        "Sensor off: the sensor's `enabled: false` -- nothing is measured, so LTI cannot use it either, and "
        "without UWB no common view has a scale (eq. 7) and no UAV can be placed. Edges absent: "
        "`estimation.drop_edges` -- the sensor still measures (LTI places from it, common views keep their "
        "UWB scale) but the type enters no factor graph, the paper's 'measurement edge absent'.",
        "A row that leaves UAVs without an estimate counts as worse than the full row (its error covers "
        "only the UAVs it placed).",
        *verdicts,
    ]
    return with_notes(markdown_table(header, rows) + "\n\nCentralized on the same measurements (reference):\n\n"
                      + markdown_table(ch, crows), notes, png, lambda f: _table3_png(results, sizes[-1], seeds, f))


def _table3_png(results: Results, n: int, seeds: list[int], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(TABLE3_LABELS)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    width = 0.27
    for ax, path, idx, unit in ((axes[0], TE, 0, "translation RMSE (m)"), (axes[1], RE, 1, "rotation RMSE (deg)")):
        for b, (name, pick) in enumerate((("paper", None), ("ours: sensor off", 0), ("ours: edges absent", 1))):
            ys, es, xs = [], [], []
            for x, key in enumerate(keys):
                at = x + (b - 1) * width
                if pick is None:
                    xs.append(at)
                    ys.append(TABLE3[key][idx])
                    es.append(0.0)
                    continue
                row = "full" if key == "full" else ABSENT[key][pick]
                ms = mean_std(_vals(results, n, seeds, row, RIPPLE, path))
                placed = _mean(results, n, seeds, row, RIPPLE, "n_initialised")
                if ms is None or (placed is not None and placed < n):
                    # no bar: its error would cover only the UAVs LTI could place
                    ax.text(at, 0.0, f"{placed or 0:.0f}/{n} placed", rotation=90, ha="center", va="bottom",
                            fontsize=7, transform=ax.get_xaxis_transform())
                    continue
                xs.append(at)
                ys.append(ms[0])
                es.append(ms[1] or 0.0)
            ax.bar(xs, ys, width, yerr=es, capsize=3, label=name, color=("0.6", "C0", "C2")[b])
        ax.set_yscale("log")
        ax.set_xticks(range(len(keys)))
        ax.set_xticklabels([TABLE3_LABELS[k].replace("Without ", "w/o ") for k in keys], fontsize=9)
        ax.set(ylabel=unit, title=f"Table III: {n} UAVs, PBM + RIPPLE, seeds {' '.join(map(str, seeds))}")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


# ----------------------------------------------------------------------------- Fig. 14
def _falls_then_saturates(ks: list[int], te: list[float | None]) -> str:
    """The claim checked on the mean tE per k: lower at the largest k than at k = 0, and the gain
    over the upper half of the k range smaller than over the lower half."""
    pts = [(k, t) for k, t in zip(ks, te) if t is not None]
    if len(pts) < 3:
        return "too few k to judge"
    mid = max(k for k, _ in pts) / 2
    t0, tmid = pts[0][1], min(pts, key=lambda p: abs(p[0] - mid))[1]
    kmid = min(pts, key=lambda p: abs(p[0] - mid))[0]
    tend = pts[-1][1]
    falls, sat = tend < t0, (tmid - tend) < (t0 - tmid)
    return (f"tE {t0:.3f} m at k = 0, {tmid:.3f} m at k = {kmid}, {tend:.3f} m at k = {pts[-1][0]}: "
            f"{'falls' if falls else 'does not fall'}, and the gain over the upper half of k is "
            f"{'smaller' if sat else 'not smaller'} than over the lower half -> the paper's claim "
            f"{'holds' if falls and sat else 'does not hold'}")


def fig14(results: Results, sizes: list[int], seeds: list[int], png: Path | None) -> str:
    header = ["UAVs", "k", "LTI tE (m)", "tE all (m)", "RE all (deg)", "rounds", "iter time (ms)", "iter pk/UAV",
              "+prior: tE all (m)", "RE all (deg)", "rounds", "iter time (ms)", "centralized tE (m)",
              "centralized +prior tE (m)"]
    rows, verdicts = [], []
    for n in sizes:
        ks = fig14_ks(n)
        for k in ks:
            init, prior = f"gnss{k}", (f"gnss{k}+prior" if k else "gnss0")

            def col(row: str, path: str, nd: int, config: str = RIPPLE) -> str:
                return fmt_pm(_vals(results, n, seeds, row, config, path), nd)

            rows.append([str(n), str(k), col(init, "rmse_lti.rmse_t_m", 3), col(init, TE, 3), col(init, RE, 2),
                         col(init, "rounds", 1), col(init, "iteration_virtual_time_ms", 1),
                         col(init, "packets.iteration_per_uav_mean", 2), col(prior, TE, 3), col(prior, RE, 2),
                         col(prior, "rounds", 1), col(prior, "iteration_virtual_time_ms", 1),
                         col(init, TE, 3, "centralized"), col(prior, TE, 3, "centralized")])
        for name, fmt in (("initial values (the paper)", "gnss{k}"), ("initial values + priors", "gnss{k}+prior")):
            te = [_mean(results, n, seeds, fmt.format(k=k) if k else "gnss0", RIPPLE, TE) for k in ks]
            rd = [_mean(results, n, seeds, fmt.format(k=k) if k else "gnss0", RIPPLE, "rounds") for k in ks]
            have = [(k, r) for k, r in zip(ks, rd) if r is not None]
            conv = (f"rounds {have[0][1]:.1f} at k = {have[0][0]} and {have[-1][1]:.1f} at k = {have[-1][0]}"
                    if have else "no rounds")
            verdicts.append(f"{n} UAVs, GNSS as {name}: {_falls_then_saturates(ks, te)}; convergence: {conv}.")
    notes = [
        "PBM + RIPPLE on the Table II scenario with k UAVs holding a GNSS fix (truth in UAV 1's frame plus "
        "zero-mean Gaussian noise, variance 0.1 per axis: `sensors.gnss`; the k UAVs are the first k of a "
        "seeded permutation of UAVs 2..N, nested in k). tE / RE: RMSE over every UAV (eqs. 14-15); LTI tE: "
        "the initial values' error (determined UAVs); rounds / iter time: until every node stopped.",
        "Initial values (the paper's section VI-F): a GNSS UAV takes its fix as its position once LTI placed "
        "it, and its neighbours build on that. +prior (beyond the paper): the fix is also a position factor in "
        "the UAV's own local graph and in the centralized problem.",
        f"The paper gives Fig. 14 as a plot without values; its text: {FIG14_CLAIM}.",
        *verdicts,
    ]
    return with_notes(markdown_table(header, rows), notes, png, lambda f: _fig14_png(results, sizes[-1], seeds, f))


def _fig14_png(results: Results, n: int, seeds: list[int], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ks = fig14_ks(n)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    lines = (("PBM+RIPPLE, GNSS init", "gnss{k}", RIPPLE, "C2", "-"),
             ("PBM+RIPPLE, GNSS init + prior", "gnss{k}+prior", RIPPLE, "C1", "-"),
             ("centralized, GNSS init", "gnss{k}", "centralized", "k", ":"),
             ("centralized, GNSS init + prior", "gnss{k}+prior", "centralized", "0.5", ":"))
    lti = [mean_std(_vals(results, n, seeds, f"gnss{k}", RIPPLE, "rmse_lti.rmse_t_m")) for k in ks]
    axes[0].plot([k for k, m in zip(ks, lti) if m], [m[0] for m in lti if m], "--", color="C0", marker="s", ms=4,
                 label="initial values (LTI + GNSS), determined UAVs")
    for ax, path, unit in ((axes[0], TE, "translation RMSE, all UAVs (m)"), (axes[1], RE, "rotation RMSE (deg)"),
                           (axes[2], "rounds", "rounds to convergence")):
        for label, fmt, config, colour, ls in lines:
            if path == "rounds" and config == "centralized":
                continue
            xs, ys, es = [], [], []
            for k in ks:
                ms = mean_std(_vals(results, n, seeds, fmt.format(k=k) if k else "gnss0", config, path))
                if ms is None:
                    continue
                xs.append(k)
                ys.append(ms[0])
                es.append(ms[1] or 0.0)
            ax.errorbar(xs, ys, yerr=es, color=colour, ls=ls, marker="o", ms=4, capsize=3, label=label)
        ax.set(xlabel="UAVs with GNSS (k)", ylabel=unit, xticks=ks,
               title=f"Fig. 14: {n} UAVs, seeds {' '.join(map(str, seeds))}")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


# ----------------------------------------------------------------------------- Fig. 13
FIG13_MODELS = (("nbm", "ripple-nbm"), ("pbm", "ripple-pbm"))
EDGE_TYPES = ("distance", "detection", "common_view")


def _period_vals(results: Results, n: int, seeds: list[int], config: str, p: int, path: str) -> list:
    """``path`` of period ``p``'s row (summary ``periods``) of every seed's run."""
    out = []
    for sd in seeds:
        rows = _get(results.get((n, sd, f"brownian/{config}")), "periods") or []
        out.append(_get(rows[p], path) if p < len(rows) else None)
    return out


def _n_periods(results: Results, n: int, seeds: list[int]) -> int:
    return max((len(_get(results.get((n, sd, f"brownian/{c}")), "periods") or [])
                for sd in seeds for _, c in FIG13_MODELS), default=0)


def _pmean(results: Results, n: int, seeds: list[int], config: str, p: int, path: str) -> float | None:
    ms = mean_std(_period_vals(results, n, seeds, config, p, path))
    return None if ms is None else ms[0]


def _thirds(vals: list[float | None]) -> tuple[float, float] | None:
    """Mean of the first and of the last third of the periods (at least one period each)."""
    k = max(len(vals) // 3, 1)
    first, last = [v for v in vals[:k] if v is not None], [v for v in vals[-k:] if v is not None]
    if len(vals) < 2 or not first or not last:
        return None
    return sum(first) / len(first), sum(last) / len(last)


def _fig13_verdicts(results: Results, n: int, seeds: list[int], periods: int) -> list[str]:
    from scipy.stats import spearmanr

    ps = list(range(periods))
    out = []
    dist = [_pmean(results, n, seeds, "ripple-pbm", p, "mean_distance_m") for p in ps]
    th = _thirds(dist)
    if th is not None:
        out.append(f"{n} UAVs: mean inter-UAV distance {th[0]:.1f} m over the first third of the periods, "
                   f"{th[1]:.1f} m over the last third.")
    for model, config in FIG13_MODELS:
        parts = []
        for e in EDGE_TYPES:
            th = _thirds([_pmean(results, n, seeds, config, p, f"edges_per_uav.{e}") for p in ps])
            if th is not None:
                parts.append(f"{e} {th[0]:.2f} -> {th[1]:.2f}")
        if parts:
            out.append(f"{model.upper()} edges per UAV, first third -> last third of the periods: {', '.join(parts)}.")
    growth = {}
    for model, config in FIG13_MODELS:
        for path, what, unit in ((TE, "tE", "m"), (RE, "RE", "deg")):
            vals = [_pmean(results, n, seeds, config, p, path) for p in ps]
            th = _thirds(vals)
            if th is None:
                continue
            pts = [(p, v) for p, v in zip(ps, vals) if v is not None]
            rho = spearmanr([p for p, _ in pts], [v for _, v in pts]).statistic if len(pts) >= 3 else float("nan")
            growth[model, what] = th[1] - th[0]
            out.append(f"{model.upper()} + RIPPLE {what}: {th[0]:.3f} {unit} over the first third, {th[1]:.3f} "
                       f"{unit} over the last (Spearman rho against the period {rho:+.2f}): the error "
                       f"{'grows' if th[1] > th[0] else 'does not grow'} as the network thins.")
    for what in ("tE", "RE"):
        if ("nbm", what) in growth and ("pbm", what) in growth:
            gn, gp = growth["nbm", what], growth["pbm", what]
            better = sum(1 for p in ps if None not in (a := _pmean(results, n, seeds, "ripple-pbm", p,
                                                                     TE if what == "tE" else RE),
                                                         b := _pmean(results, n, seeds, "ripple-nbm", p,
                                                                     TE if what == "tE" else RE)) and a < b)
            out.append(f"{what}: PBM below NBM in {better} of {periods} periods; growth first -> last third "
                       f"PBM {gp:+.3f}, NBM {gn:+.3f}: the paper's 'PBM tolerates sparsity better' "
                       f"{'holds' if gp < gn and better > periods / 2 else 'does not hold'} on {what}.")
    return out


def _period_time(results: Results, n: int, seeds: list[int], p: int) -> str:
    """The period's start time: the same for every seed (periods are a fixed interval apart), so one
    number, not a mean ± 0; "—" when no seed reached the period."""
    ts = sorted({round(t, 6) for t in _period_vals(results, n, seeds, "ripple-pbm", p, "time_s") if t is not None})
    return DASH if not ts else " / ".join(f"{t:g}" for t in ts)


def fig13(results: Results, sizes: list[int], seeds: list[int], png: Path | None) -> str:
    header = ["UAVs", "period", "t (s)", "mean distance (m)"]
    for model, _ in FIG13_MODELS:
        m = model.upper()
        header += [f"{m} edges/UAV dist", "det", "cv"]
    for model, _ in FIG13_MODELS:
        header += [f"{model.upper()}+RIPPLE tE all (m)", "RE all (deg)", "determined"]
    header += ["centralized tE all (m)", "RE all (deg)"]
    rows, verdicts = [], []
    for n in sizes:
        periods = _n_periods(results, n, seeds)
        for p in range(periods):
            def col(config: str, path: str, nd: int, p: int = p) -> str:
                return fmt_pm(_period_vals(results, n, seeds, config, p, path), nd)

            row = [str(n), str(p), _period_time(results, n, seeds, p), col("ripple-pbm", "mean_distance_m", 1)]
            for _, config in FIG13_MODELS:
                row += [col(config, f"edges_per_uav.{e}", 2) for e in EDGE_TYPES]
            for _, config in FIG13_MODELS:
                row += [col(config, TE, 3), col(config, RE, 2), col(config, "n_determined", 1)]
            row += [col("ripple-pbm", "centralized_rmse_all.rmse_t_m", 3),
                    col("ripple-pbm", "centralized_rmse_all.rmse_r_deg", 2)]
            rows.append(row)
        verdicts += _fig13_verdicts(results, n, seeds, periods)
    notes = [
        "Brownian motion (section VI-E): every period each UAV takes a zero-mean Gaussian position step. The "
        "paper states the step as 'zero mean, t variance' and gives neither its size nor the number of steps; "
        f"ours (our choice, not the paper's): `{' '.join(FIG13_MOTION)}` (5 m std per axis per 1 s period, no "
        "yaw step), before any `--set`. Each period every UAV measures again and re-estimates from its last "
        "estimate (online periods, docs/ARCHITECTURE.md).",
        "Edges/UAV: mean local-graph edges per UAV by type at the end of the period (dist: UWB distance, det: "
        "detection, cv: common view); mean distance: over every pair of UAVs, truth. tE / RE all: RMSE over every "
        "UAV with an estimate in the period (eqs. 14-15); determined: UAVs the period's measurements determine. "
        "Centralized: every measurement of the period in one solve from the PBM run's LTI start of the period.",
        f"The paper gives Fig. 13 as a plot without values; its text: {FIG13_CLAIM}.",
        *verdicts,
    ]
    return with_notes(markdown_table(header, rows, left=2), notes, png,
                      lambda f: _fig13_png(results, sizes[-1], seeds, f))


def _fig13_png(results: Results, n: int, seeds: list[int], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    periods = _n_periods(results, n, seeds)
    ps = list(range(periods))
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.4))
    dist = [_pmean(results, n, seeds, "ripple-pbm", p, "mean_distance_m") for p in ps]
    styles = {"nbm": "--", "pbm": "-"}
    for model, config in FIG13_MODELS:
        for e, colour in zip(EDGE_TYPES, ("C0", "C3", "C2")):
            xs, ys = [], []
            for p, d in zip(ps, dist):
                v = _pmean(results, n, seeds, config, p, f"edges_per_uav.{e}")
                if d is not None and v is not None:
                    xs.append(d)
                    ys.append(v)
            axes[0].plot(xs, ys, styles[model], color=colour, marker="o", ms=3, label=f"{model.upper()} {e}")
    axes[0].set(xlabel="mean inter-UAV distance (m)", ylabel="local-graph edges per UAV",
                title=f"Fig. 13d: {n} UAVs, seeds {' '.join(map(str, seeds))}")
    axes[0].legend(fontsize=7)
    t = [_pmean(results, n, seeds, "ripple-pbm", p, "time_s") for p in ps]
    lines = [(f"{m.upper()} + RIPPLE", c, "", ("C0" if m == "nbm" else "C2"), styles[m]) for m, c in FIG13_MODELS]
    lines.append(("centralized (period's)", "ripple-pbm", "centralized_", "k", ":"))
    for ax, key, unit in ((axes[1], "rmse_t_m", "translation RMSE, all UAVs (m)"),
                          (axes[2], "rmse_r_deg", "rotation RMSE, all UAVs (deg)")):
        for label, config, pre, colour, ls in lines:
            xs, ys, es = [], [], []
            for p in ps:
                ms = mean_std(_period_vals(results, n, seeds, config, p, f"{pre}rmse_all.{key}"))
                if ms is None or t[p] is None:
                    continue
                xs.append(t[p])
                ys.append(ms[0])
                es.append(ms[1] or 0.0)
            ax.errorbar(xs, ys, yerr=es, color=colour, ls=ls, marker="o", ms=3, capsize=2, label=label)
        ax.set(xlabel="time (s)", ylabel=unit, title=f"Fig. 13e: {n} UAVs under Brownian motion")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


__all__ = ["DASH", "fig13", "fig14", "table3"]
