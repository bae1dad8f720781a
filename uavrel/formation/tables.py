"""Summaries of the benchmark folders: markdown and CSV tables, PNG plots (matplotlib Agg).

Pure functions from the JSONL records on disk to tables (lists of rows) and files; nothing
here runs an estimator. The CLI prints the tables it gets back.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from uavrel.formation.bench import PAPER_BASELINES, _key, read_jsonl
from uavrel.formation.paper_values import TABLE3, TABLE4, improvement_from_errors


def _write(out: Path, name: str, header: list[str], rows: list[list]) -> str:
    out.mkdir(parents=True, exist_ok=True)
    with (out / f"{name}.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    fmt = lambda v: f"{v:.2f}" if isinstance(v, float) else str(v)
    md = "| " + " | ".join(header) + " |\n|" + "---|" * len(header) + "\n"
    md += "".join("| " + " | ".join(fmt(v) for v in r) + " |\n" for r in rows)
    (out / f"{name}.md").write_text(md)
    return md


def _best_baseline(means: dict[str, float]) -> float:
    """Lowest mean error among the paper's baselines present (ARAP, SDP, EKF); ablations such
    as ``arap_mds`` are shown in the tables but are not what the paper compares against."""
    vals = [means[m] for m in PAPER_BASELINES if m in means]
    return min(vals) if "wcs" in means and vals else float("nan")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def static_summary(out: Path, radii, sigmas, methods) -> tuple[str, list[dict]]:
    """Mean per-node error per (R, sigma, method); CDF plots at R = 40 and 50; mean vs R."""
    rows, checks = [], []
    per = {}
    for R in radii:
        for s in sigmas:
            recs = read_jsonl(out / "static" / f"{_key(R, s)}.jsonl")
            if not recs:
                continue
            errs = {m: np.concatenate([r["errors"][m] for r in recs]) for m in methods}
            per[(R, s)] = errs
            means = {m: float(errs[m].mean()) for m in methods}
            best_other = _best_baseline(means)
            rows.append([R, s, len(recs), float(np.mean([r["n_lcc"] for r in recs])),
                         float(np.mean([r["mean_degree"] for r in recs]))]
                        + [means[m] for m in methods]
                        + ["yes" if means.get("wcs", np.inf) < best_other else "NO"])
            checks.append({"R": R, "sigma": s, "topologies": len(recs), **means})
    header = ["R_m", "sigma_m", "topologies", "lcc_nodes", "mean_degree"] + \
             [f"{m}_mean_err_m" for m in methods] + ["wcs_below_arap_sdp_ekf"]
    md = _write(out, "static_mean_error", header, rows)
    md += "\nLocalisable part only (largest certified globally rigid set; topologies with one):\n\n"
    md += _write(out, "static_mean_error_rigid", *_rigid_rows(out, radii, sigmas, methods, checks))
    md += ("\nLocalisable part only (every certified globally rigid set, each aligned "
           "separately):\n\n")
    md += _write(out, "static_mean_error_rigid_sets",
                 *_rigid_rows(out, radii, sigmas, methods, checks, field="errors_rigid_sets",
                              count="n_rigid_set_nodes", tag="rigid_sets"))
    md += RIGID_SETS_NOTE
    with (out / "static_mean_error_rigid_sets.md").open("a") as fh:
        fh.write(RIGID_SETS_NOTE)
    plt = _plt()
    for R in (40, 50):
        present = [s for s in sigmas if (R, s) in per]
        if not present:
            continue
        fig, axes = plt.subplots(1, len(present), figsize=(4.5 * len(present), 3.6), squeeze=False)
        for ax, s in zip(axes[0], present):
            for m in methods:
                e = np.sort(per[(R, s)][m])
                ax.plot(e, np.arange(1, len(e) + 1) / len(e), label=m.upper())
            ax.set_title(f"R = {R} m, sigma = {s} m"); ax.set_xlabel("node error (m)")
            ax.set_ylabel("CDF"); ax.grid(alpha=0.3); ax.legend()
        fig.tight_layout(); fig.savefig(out / f"static_cdf_R{R}.png", dpi=110); plt.close(fig)
    fig, axes = plt.subplots(1, len(sigmas), figsize=(4.5 * len(sigmas), 3.6), squeeze=False)
    for ax, s in zip(axes[0], sigmas):
        rs = [R for R in radii if (R, s) in per]
        for m in methods:
            ax.plot(rs, [per[(R, s)][m].mean() for R in rs], marker="o", label=m.upper())
        ax.set_title(f"sigma = {s} m"); ax.set_xlabel("ranging radius R (m)")
        ax.set_ylabel("mean node error (m)"); ax.grid(alpha=0.3); ax.legend()
    fig.tight_layout(); fig.savefig(out / "static_mean_vs_R.png", dpi=110); plt.close(fig)
    return md, checks


def written_files(out: Path, prefix: str) -> list[Path]:
    """The summary files (markdown, CSV, PNG) of one benchmark in ``out``, for the CLI to list."""
    return sorted(p for p in Path(out).glob(f"{prefix}*") if p.suffix in (".md", ".csv", ".png"))


RIGID_SETS_NOTE = ("\nrigid_sets_memberships counts a node once per certified rigid set it is in (sets overlap, "
                   "so it can exceed the node count); rigid_sets_distinct_nodes counts each node once and "
                   "never exceeds lcc_nodes.\n")


def _rigid_rows(out: Path, radii, sigmas, methods, checks: list[dict], field: str = "errors_rigid",
                count: str = "n_rigid", tag: str = "rigid") -> tuple[list[str], list[list]]:
    rows = []
    for R in radii:
        for s in sigmas:
            recs = [r for r in read_jsonl(out / "static" / f"{_key(R, s)}.jsonl")
                    if r.get(field) and all(r[field].get(m) for m in methods)]
            if not recs:
                continue
            errs = {m: np.concatenate([r[field][m] for r in recs]) for m in methods}
            means = {m: float(errs[m].mean()) for m in methods}
            best_other = _best_baseline(means)
            distinct = ([float(np.mean([r["n_rigid_distinct"] for r in recs]))]
                        if tag == "rigid_sets" and all("n_rigid_distinct" in r for r in recs) else
                        ["—"] if tag == "rigid_sets" else [])
            rows.append([R, s, len(recs), float(np.mean([r[count] for r in recs]))] + distinct
                        + [float(np.mean([r["n_lcc"] for r in recs]))]
                        + [means[m] for m in methods]
                        + ["yes" if means.get("wcs", np.inf) < best_other else "NO"])
            for c in checks:
                if c["R"] == R and c["sigma"] == s:
                    c[tag] = means
    counts = ["rigid_sets_memberships", "rigid_sets_distinct_nodes"] if tag == "rigid_sets" else [f"{tag}_nodes"]
    header = ["R_m", "sigma_m", "topologies"] + counts + ["lcc_nodes"] + \
             [f"{m}_mean_err_m" for m in methods] + ["wcs_below_arap_sdp_ekf"]
    return header, rows


def tracking_summary(out: Path, settings, methods) -> tuple[str, str, list[dict]]:
    """Tables III (all slots) and IV (slots 50-100) with the improvement over the best of the
    paper's baselines (ARAP, EKF, SDP), beside the paper's figure; per-slot plots."""
    rows3, rows4, checks = [], [], []
    plt = _plt()
    fig, axes = plt.subplots(1, max(len(settings), 1), figsize=(4.5 * len(settings), 3.6), squeeze=False)
    for ax, (R, s) in zip(axes[0], settings):
        recs = read_jsonl(out / "tracking" / f"{_key(R, s)}.jsonl")
        if not recs:
            continue
        curves = {m: np.array([r["per_slot"][m] for r in recs]) for m in methods}
        for rows, lo, paper, name in ((rows3, 0, TABLE3, "all"), (rows4, 50, TABLE4, "50-100")):
            if curves["wckf"].shape[1] <= lo:
                continue                                   # runs shorter than 50 slots
            means = {m: float(curves[m][:, lo:].mean()) for m in methods}
            base = min(means[m] for m in PAPER_BASELINES if m in means)
            imp = 100.0 * (base - means["wckf"]) / base
            others = min(v for m, v in means.items() if m != "wckf")
            imp_all = 100.0 * (others - means["wckf"]) / others
            p = paper.get((int(R), int(s)))
            rows.append([R, s, len(recs), imp, p["pct"] if p else float("nan"),
                         improvement_from_errors(p) if p else float("nan"), imp_all]
                        + [means[m] for m in methods])
            checks.append({"R": R, "sigma": s, "slots": name, "runs": len(recs),
                           "improvement_pct": imp, **means})
        for m in methods:
            ax.plot(curves[m].mean(axis=0), label=m.upper())
        ax.set_title(f"R = {R} m, sigma = {s} m ({len(recs)} runs)")
        ax.set_xlabel("time slot (s)"); ax.set_ylabel("mean node error (m)")
        ax.grid(alpha=0.3); ax.legend()
    fig.tight_layout(); fig.savefig(out / "tracking_error_vs_slot.png", dpi=110); plt.close(fig)
    header = ["R_m", "sigma_m", "runs", "wckf_improvement_pct", "paper_pct_printed",
              "paper_pct_from_its_errors", "improvement_vs_all_others_pct"] + [f"{m}_err_m" for m in methods]
    md3 = _write(out, "tracking_table3", header, rows3)
    md4 = _write(out, "tracking_table4_slots50_100", header, rows4)
    return md3, md4, checks


def runtime_summary(out: Path, sizes, methods) -> tuple[str, list[dict]]:
    rows, checks = [], []
    for n in sizes:
        recs = read_jsonl(out / "runtime" / f"n{n}.jsonl")
        if not recs:
            continue
        t = {m: float(np.mean([r["time_s"][m] for r in recs])) for m in methods}
        # median over every timed run (topologies x interleaved repeats): robust to the
        # load spikes of a shared machine, and computed from the same side-by-side runs
        med = {m: float(np.median([x for r in recs for x in r.get("times_s", {}).get(m, [r["time_s"][m]])]))
               for m in methods}
        it = {m: float(np.mean([r["iterations"][m] for r in recs])) for m in methods}
        er = {m: float(np.mean([r["mean_error_m"][m] for r in recs])) for m in methods}
        both = {"wcs", "arap"} <= set(methods)
        rows.append([n, len(recs), float(np.mean([r["n_lcc"] for r in recs]))]
                    + [t[m] for m in methods] + [med[m] for m in methods]
                    + [it[m] for m in methods] + [er[m] for m in methods]
                    + (["yes" if t["wcs"] <= t["arap"] else "NO",
                        "yes" if med["wcs"] <= med["arap"] else "NO"] if both else []))
        checks.append({"n": n, **{f"{m}_s": t[m] for m in methods}, **{f"{m}_median_s": med[m] for m in methods}})
    header = ["n", "topologies", "lcc_nodes"] + [f"{m}_time_s" for m in methods] + \
             [f"{m}_median_s" for m in methods] + \
             [f"{m}_iterations" for m in methods] + [f"{m}_mean_err_m" for m in methods] + \
             (["wcs_not_slower", "wcs_not_slower_median"] if {"wcs", "arap"} <= set(methods) else [])
    md = _write(out, "runtime", header, rows)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for m in methods:
        ax.plot([c["n"] for c in checks], [c[f"{m}_s"] for c in checks], marker="o", label=m.upper())
    ax.set_xlabel("nodes n"); ax.set_ylabel("time per solve (s)"); ax.grid(alpha=0.3); ax.legend()
    fig.tight_layout(); fig.savefig(out / "runtime.png", dpi=110); plt.close(fig)
    return md, checks
