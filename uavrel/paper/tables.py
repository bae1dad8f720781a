"""Markdown tables (and PNG figures) of the paper experiments: ours as mean ± std over the seeds,
the paper's value beside each.

``results`` maps (size, seed, configuration) to a run's result (:mod:`uavrel.paper.runs`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from pathlib import Path

from uavrel.paper.runs import EDGE_TYPES, GRAPHS
from uavrel.paper.values import BASELINES, METHOD_LABELS, NOT_BUILT, TABLE1, TABLE2

DASH = "—"
Results = dict[tuple[int, int, str], dict]
PBM_SCHEMES = ("parallel", "sequential", "ripple")
PAPER_ACCT = "iteration_virtual_time_paper_ms"
COLOURS = {"parallel": "C1", "sequential": "C0", "ripple": "C2"}     # as uavrel report's Fig. 9


def mean_std(values: Iterable[float | None]) -> tuple[float, float | None, int] | None:
    """Mean, sample standard deviation (None for one value) and count of the values that are
    numbers; None when there are none."""
    v = [float(x) for x in values if x is not None and not (isinstance(x, float) and math.isnan(x))]
    if not v:
        return None
    m = sum(v) / len(v)
    sd = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else None
    return m, sd, len(v)


def fmt_pm(values: Iterable[float | None], nd: int = 3) -> str:
    """``mean ± std`` with ``nd`` decimals (sample std over the values); one value alone; "—" for none."""
    ms = mean_std(values)
    if ms is None:
        return DASH
    m, sd, _ = ms
    return f"{m:.{nd}f}" if sd is None else f"{m:.{nd}f} ± {sd:.{nd}f}"


def with_notes(tables: str, notes: list[str], png: Path | None = None,
               draw: Callable[[Path], None] | None = None) -> str:
    """An experiment's markdown: its tables, then its notes as a bullet list. With ``png``, ``draw``
    writes the figure first and a last note names it, so every experiment says where its PNG is
    in the same words."""
    if png is not None and draw is not None:
        draw(png)
        notes = [*notes, f"Figure: `{png}` (written by the command)."]
    return tables + "\n\n" + "\n".join(f"- {x}" for x in notes)


def fmt_paper(x: float | None) -> str:
    """A paper figure as the paper prints it."""
    return DASH if x is None else f"{x:g}"


def markdown_table(header: list[str], rows: list[list[str]], left: int = 2) -> str:
    """A markdown table: the first ``left`` columns (names) left-aligned, the figures right-aligned."""
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---" if k < left else "---:" for k in range(len(header))) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _get(d: dict | None, path: str):
    for k in path.split("."):
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def _over_seeds(results: Results, size: int, seeds: list[int], config: str, path: str) -> list:
    return [_get(results.get((size, sd, config)), path) for sd in seeds]


def _cfg(method: str) -> str:
    return method if method in ("centralized", *BASELINES) else f"{method}-pbm"


# ----------------------------------------------------------------------------- Table I
def table1(results: Results, sizes: list[int], seeds: list[int]) -> str:
    header = ["UAVs", "model", "distance", "paper", "detection", "paper", "common view", "paper",
              "build (ms)", "paper (ms)"]
    rows = []
    for n in sizes:
        for model in ("nbm", "pbm"):
            p = TABLE1.get(n, {}).get(model, {})
            row = [str(n), model.upper()]
            for t in EDGE_TYPES:
                row += [fmt_pm(_over_seeds(results, n, seeds, GRAPHS, f"{model}.edges.{t}"), 2), fmt_paper(p.get(t))]
            row += [fmt_pm(_over_seeds(results, n, seeds, GRAPHS, f"{model}.build_ms_mean"), 1),
                    fmt_paper(p.get("time_ms"))]
            rows.append(row)
    clock = next((r["nbm"].get("compute_clock") for (_, _, c), r in results.items() if c == GRAPHS), "modelled")
    notes = [
        "Mean edges per UAV in its local graph, by type (NBM: the edges incident to the UAV; PBM: also "
        "those among its neighbours), over the UAVs that have a local graph.",
        f"Build: per UAV, the {clock} compute of turning its measurements into local-graph edges -- "
        "common-view matching and verification of its own edges as Init_cmds arrive and, for PBM, of the "
        "edges among its neighbours, plus the edge selection (the paper does not say what its time covers).",
    ]
    return with_notes(markdown_table(header, rows), notes)


# ----------------------------------------------------------------------------- Table II
def _ratios(results: Results, size: int, seeds: list[int], num: str, den: str, key: str) -> list[float | None]:
    out: list[float | None] = []
    for sd in seeds:
        a = _get(results.get((size, sd, _cfg(num))), key)
        b = _get(results.get((size, sd, _cfg(den))), key)
        out.append(a / b if a is not None and b else None)
    return out


def table2(results: Results, sizes: list[int], seeds: list[int]) -> str:
    header = ["UAVs", "method", "tE all (m)", "paper tE (m)", "RE all (deg)", "paper RE (deg)", "determined / N",
              "well-det. n", "well-det. tE (m)", "well-det. RE (deg)", "iter time (ms)",
              "iter time, paper acct. (ms)", "paper time (ms)"]
    rows = []
    for n in sizes:
        for method in ("centralized", *PBM_SCHEMES, *BASELINES, *NOT_BUILT):
            pt, pr, ptime = TABLE2.get(n, {}).get(method, (None, None, None))
            label = METHOD_LABELS[method]
            if method in NOT_BUILT:
                rows.append([str(n), label, "not built yet", fmt_paper(pt), "not built yet", fmt_paper(pr),
                             DASH, DASH, DASH, DASH, "not built yet", DASH, fmt_paper(ptime)])
                continue

            def col(path: str, nd: int, method: str = method) -> str:
                return fmt_pm(_over_seeds(results, n, seeds, _cfg(method), path), nd)

            rows.append([str(n), label, col("rmse_all.rmse_t_m", 3), fmt_paper(pt), col("rmse_all.rmse_r_deg", 2),
                         fmt_paper(pr), f"{col('n_determined', 1)} / {n}", col("rmse_well_determined.n", 1),
                         col("rmse_well_determined.rmse_t_m", 3), col("rmse_well_determined.rmse_r_deg", 2),
                         col("iteration_virtual_time_ms", 1), col(PAPER_ACCT, 1), fmt_paper(ptime)])
    out = markdown_table(header, rows)

    rh = ["UAVs", "RIPPLE/parallel", "RIPPLE/parallel, paper acct.", "paper", "RIPPLE/sequential",
          "RIPPLE/sequential, paper acct.", "paper"]
    rr = []
    for n in sizes:
        p = TABLE2.get(n)
        row = [str(n)]
        for den in ("parallel", "sequential"):
            row += [fmt_pm(_ratios(results, n, seeds, "ripple", den, "iteration_virtual_time_ms"), 3),
                    fmt_pm(_ratios(results, n, seeds, "ripple", den, PAPER_ACCT), 3),
                    DASH if p is None else f"{p['ripple'][2] / p[den][2]:.3f}"]
        rr.append(row)
    notes = [
        "tE / RE all: RMSE over every UAV (eqs. 14-15, as the paper's Table II); the UAVs LTI could only "
        "guess keep their guess. Determined: the UAVs the measurements determine (at the true poses); "
        "well-det.: those of them the measurements determine well (uavrel/observability.py).",
        "iter time: virtual time of the iteration phases (centralized: the central solve after LTI) on the "
        "project's clock; paper acct.: the same runs charged as the paper's section V-C counts time "
        f"(summary key `{PAPER_ACCT}`; {DASH} where a summary lacks it).",
        "Ratios: RIPPLE's iteration time over the other scheme's, per seed, then mean ± std over the seeds.",
        "DGS: two-stage distributed Gauss-Seidel on the same measurements (common-view pose edges with UWB "
        "scale, bearings and re-linearised ranges in the pose passes: 'DGS (range-extended)', BASELINES.md 1.6); "
        "ASAPP: its DGS initialisation (50 + 50 sweeps) then Poisson-clock gradient steps with the paper's "
        "step 5e-4 and rate 1000 Hz (BASELINES.md 2.7; uavrel/schemes/baseline_node.py).",
    ]
    return with_notes(out + "\n\nIteration time ratios:\n\n" + markdown_table(rh, rr, left=1), notes)


# ----------------------------------------------------------------------------- Fig. 9
def _time_to(summary: dict, factor: float = 1.1) -> float | None:
    """Iteration virtual time until the translation RMSE (determined UAVs) first came within
    ``factor`` of its final value."""
    rows = [r for r in summary.get("per_round", []) if r["virtual_time_ms"] >= summary["lti_virtual_time_ms"]]
    if not rows:
        return None
    final = rows[-1]["rmse_t_m"]
    first = next(r for r in rows if r["rmse_t_m"] <= factor * final)
    return first["virtual_time_ms"] - summary["lti_virtual_time_ms"]


def fig9(results: Results, sizes: list[int], seeds: list[int], png: Path | None) -> str:
    header = ["UAVs", "method", "rounds", "iter time (ms)", "iter time, paper acct. (ms)", "to 1.1× final tE (ms)",
              "tE determined (m)", "tE all (m)", "paper tE (m)", "paper time (ms)"]
    rows = []
    for n in sizes:
        for method in ("centralized", *PBM_SCHEMES):
            pt, _, ptime = TABLE2.get(n, {}).get(method, (None, None, None))
            runs = [results.get((n, sd, _cfg(method))) for sd in seeds]

            def col(path: str, nd: int, method: str = method) -> str:
                return fmt_pm(_over_seeds(results, n, seeds, _cfg(method), path), nd)

            to = DASH if method == "centralized" else fmt_pm([_time_to(r) if r else None for r in runs], 1)
            rounds = DASH if method == "centralized" else col("rounds", 1)
            rows.append([str(n), METHOD_LABELS[method], rounds, col("iteration_virtual_time_ms", 1),
                         col(PAPER_ACCT, 1), to, col("rmse_t_m", 3), col("rmse_all.rmse_t_m", 3),
                         fmt_paper(pt), fmt_paper(ptime)])
    notes = [
        "Error against iteration virtual time, per scheme (PBM), as the paper's Fig. 9; the figure plots the "
        "translation and rotation RMSE over the determined UAVs after each round, one line per seed.",
        "The paper gives Fig. 9 as a plot only; its Table II row for the same swarm size is beside ours "
        "(its text: RIPPLE converges about as fast as parallel, sequential and centralized take longer).",
    ]
    return with_notes(markdown_table(header, rows), notes, png, lambda f: _fig9_png(results, sizes, seeds, f))


def _fig9_png(results: Results, sizes: list[int], seeds: list[int], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(len(sizes), 2, figsize=(12, 4.2 * len(sizes)), squeeze=False)
    for ax, n in zip(axes, sizes):
        for k, sd in enumerate(seeds):
            c = results.get((n, sd, "centralized"))
            if c:
                for a, key in zip(ax, ("rmse_t_m", "rmse_r_deg")):
                    a.plot([c["iteration_virtual_time_ms"]], [c[key]], "k*", ms=9,
                           label="Centralized (its solve time)" if k == 0 else None)
            for m in PBM_SCHEMES:
                s = results.get((n, sd, _cfg(m)))
                if not s:
                    continue
                lti = s["lti_virtual_time_ms"]
                pts = [r for r in s.get("per_round", []) if r["virtual_time_ms"] > lti]
                if not pts:
                    continue
                x = [r["virtual_time_ms"] - lti for r in pts]
                for a, key in zip(ax, ("rmse_t_m", "rmse_r_deg")):
                    a.plot(x, [r[key] for r in pts], "-", color=COLOURS[m], alpha=0.9 if k == 0 else 0.45,
                           marker="o", ms=3, markevery=[len(x) - 1], label=METHOD_LABELS[m] if k == 0 else None)
        for a, unit in zip(ax, ("translation RMSE (m)", "rotation RMSE (deg)")):
            a.set(xscale="log", xlabel="iteration virtual time (ms)", ylabel=unit,
                  title=f"{n} UAVs, seeds {' '.join(map(str, seeds))} (determined UAVs)")
            a.xaxis.set_minor_formatter(NullFormatter())
        ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


# ----------------------------------------------------------------------------- Fig. 12
def fig12(results: Results, sizes: list[int], seeds: list[int], png: Path | None) -> str:
    header = ["UAVs", *(METHOD_LABELS[m] for m in PBM_SCHEMES), "RIPPLE < parallel (seeds)"]
    rows = []
    key = "packets.iteration_per_uav_mean"
    for n in sizes:
        per = {m: _over_seeds(results, n, seeds, _cfg(m), key) for m in PBM_SCHEMES}
        fewer = sum(1 for r, p in zip(per["ripple"], per["parallel"]) if r is not None and p is not None and r < p)
        have = sum(1 for r, p in zip(per["ripple"], per["parallel"]) if r is not None and p is not None)
        rows.append([str(n), *(fmt_pm(per[m], 2) for m in PBM_SCHEMES), f"{fewer} of {have}"])
    notes = [
        "Radio packets each UAV sends in the iteration phase (state messages), mean over the UAVs, then "
        "mean ± std over the seeds.",
        "The paper gives Fig. 12 as a plot without values; its text says RIPPLE sends fewer iteration "
        "packets than parallel (it converges in fewer iterations); the last column counts the seeds on "
        "which that holds here.",
    ]
    return with_notes(markdown_table(header, rows, left=1), notes, png, lambda f: _fig12_png(results, sizes, seeds, f))


def _fig12_png(results: Results, sizes: list[int], seeds: list[int], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, m in enumerate(PBM_SCHEMES):
        xs, ys, es = [], [], []
        for n in sizes:
            ms = mean_std(_over_seeds(results, n, seeds, _cfg(m), "packets.iteration_per_uav_mean"))
            if ms is None:
                continue
            xs.append(n)
            ys.append(ms[0])
            es.append(ms[1] or 0.0)
        ax.errorbar(xs, ys, yerr=es, marker="os^"[k], capsize=3, color=COLOURS[m], label=METHOD_LABELS[m])
    ax.set(xscale="log", xticks=sizes, xlabel="UAVs", ylabel="iteration packets per UAV",
           title=f"communication cost of the iteration (Fig. 12), seeds {' '.join(map(str, seeds))}")
    ax.set_xticklabels([str(n) for n in sizes])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
