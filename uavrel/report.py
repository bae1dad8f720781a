"""``uavrel report RUN_DIR``: what a run cost and how it converged, as tables and PNG plots.

Reads any run directory (``uavrel sim`` or ``uavrel swarm up``): ``summary.json``,
``truth.json`` and the JSONL traces. Figures (paper Fig. 9-12):

* radio packets and bytes per UAV per phase (init vs iteration), sent and received;
* per-message latency: wall (swarm only: receive time minus the envelope's wall send
  time, one host clock) and virtual (link latency + air time);
* drops by cause; control-plane traffic, kept apart from the radio cost;
* the convergence curve (RMSE per round with virtual time);
* for a ``--compare`` directory: every configuration side by side, and their convergence
  against virtual time on one plot (``convergence_compare.png``, Fig. 9).

Plots go to ``RUN_DIR/report/``: ``convergence.png``, ``packets_per_uav.png``,
``topology.png`` (truth coloured by layer, the estimate beside it) and
``latency.png``. :func:`make_report` returns the tables; the CLI prints them.
"""

from __future__ import annotations

import json
import logging
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


class ReportError(ValueError):
    """A run directory that cannot be reported on; one line."""


@dataclass
class Table:
    title: str
    columns: list[str]
    rows: list[list] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)     # lines printed under the table
    compact: bool = False                               # no vertical rules (a wide table)


@dataclass
class Report:
    run_dir: Path
    tables: list[Table]
    plots: list[Path]


def _events(run: Path) -> list[dict]:
    out: list[dict] = []
    for p in sorted((run / "trace").glob("*.jsonl")):
        with open(p, "rb") as f:
            for raw in f:
                try:
                    rec = json.loads(raw)
                except ValueError:
                    continue          # a line cut by a kill
                if isinstance(rec, dict):
                    rec.setdefault("_file", p.stem)
                    out.append(rec)
    return out


def _pct(v: list[float]) -> list[str]:
    if not v:
        return ["-"] * 5
    a = np.asarray(v, dtype=float)
    return [str(len(a))] + [f"{np.percentile(a, q):.3f}" for q in (50, 90, 99)] + [f"{a.max():.3f}"]


def load(run: Path) -> tuple[dict, dict, list[dict]]:
    run = Path(run)
    if not (run / "summary.json").exists():
        raise ReportError(f"{run}: no summary.json (not a finished run directory)")
    try:
        summary = json.loads((run / "summary.json").read_text())
        truth = json.loads((run / "truth.json").read_text()) if (run / "truth.json").exists() else {}
    except ValueError as exc:
        raise ReportError(f"{run}: unreadable summary.json / truth.json ({exc})") from None
    return summary, truth, _events(run)


def fmt(x: float | None, nd: int = 3) -> str:
    """A figure for a table: ``nd`` decimals, "-" for none or NaN."""
    return "-" if x is None or x != x else f"{x:.{nd}f}"


def fmt3(x: float | None) -> str:
    """About three significant figures without an exponent: 25.1, 1.23, 0.900, 0.051, 412."""
    if x is None or x != x:
        return "-"
    if x == 0:
        return "0"
    a = abs(x)
    return f"{x:.0f}" if a >= 100 else f"{x:.1f}" if a >= 10 else f"{x:.2f}" if a >= 1 else f"{x:.3f}"


def _acc(s: dict, key: str) -> dict:
    """One of the summary's RMSE groups; ``rmse_determined`` falls back to the top-level figures."""
    if key in s:
        return s[key]
    if key == "rmse_determined":
        return {"n": s.get("n_determined"), "rmse_t_m": s["rmse_t_m"], "rmse_r_deg": s["rmse_r_deg"],
                "rmse_r_geodesic_deg": s.get("rmse_r_geodesic_deg")}
    return {}


def all_uavs_label(s: dict) -> str:
    """``"all 20 UAVs"``, or ``"all 18 estimated UAVs (of 20)"`` when some have no estimate."""
    n_all, n = _acc(s, "rmse_all").get("n", s["n_uavs"]), s["n_uavs"]
    return f"all {n} UAVs" if n_all == n else f"all {n_all} estimated UAVs (of {n})"


def accuracy_rows(s: dict) -> list[list[str]]:
    """The headline of a run: the error over all UAVs first, then over the determined and the
    well-determined ones with their counts (translation m / rotation deg, eq. 14-15)."""
    def tr(a: dict) -> str:
        return f"{fmt(a.get('rmse_t_m'))} m / {fmt(a.get('rmse_r_deg'))}°" if a else "-"
    det, well = _acc(s, "rmse_determined"), _acc(s, "rmse_well_determined")
    rows = [[f"error over {all_uavs_label(s)} (RMSE t / R)", tr(_acc(s, "rmse_all"))],
            [f"error over the determined UAVs ({det.get('n', s.get('n_determined'))})", tr(det)]]
    if well:
        rows.append([f"error over the well-determined UAVs ({well.get('n')})", tr(well)])
    return rows


#: Undetermined UAVs listed by name under a table; the rest are counted.
MAX_UNDETERMINED_LINES = 10


def coverage_notes(s: dict, cap: int = MAX_UNDETERMINED_LINES) -> list[str]:
    """Under the headline: a warning when some UAVs are not determined, and one line per such
    UAV naming the measurement it lacks (summary key ``undetermined``, uavrel/coverage.py)."""
    n, n_det = int(s["n_uavs"]), int(s.get("n_determined", s["n_uavs"]))
    if n_det >= n:
        return []
    n_est = int(_acc(s, "rmse_all").get("n", n))
    k = n_est - n_det                      # the undetermined ones with an estimate
    them = "them" if k == n - n_det else f"the {k} of them with an estimate"
    lines = [f"warning: {n - n_det} of {n} UAVs are not determined by the measurements; the error over "
             f"{all_uavs_label(s)} includes {them}"]
    und = s.get("undetermined")
    if und is None:
        return lines
    lines += [f"  {u['reason']}" for u in und[:cap]]
    if len(und) > cap:
        lines.append(f"  ... and {len(und) - cap} more (summary.json: undetermined)")
    if und:
        lines.append("  (a rotation is pinned by a common view with a determined UAV or detections of 2; "
                     "a position by a common view, a detection and a range, or ranges to 3)")
    return lines


def build_tables(summary: dict, events: list[dict]) -> list[Table]:
    n = int(summary["n_uavs"])
    kind = {"init": "init", "state": "iteration"}
    sent_p: dict[int, Counter] = defaultdict(Counter)
    sent_b: dict[int, Counter] = defaultdict(Counter)
    recv_p: dict[int, Counter] = defaultdict(Counter)
    wall: dict[str, list[float]] = defaultdict(list)
    virt: dict[str, list[float]] = defaultdict(list)
    drops: Counter = Counter()
    ctrl: dict[str, Counter] = defaultdict(Counter)
    for e in events:
        ev = e.get("ev")
        if ev == "sent" and e.get("type") in kind:
            sent_p[e["uav"]][kind[e["type"]]] += 1
            sent_b[e["uav"]][kind[e["type"]]] += e["bytes"]
        elif ev == "recv" and e.get("type") in kind:
            recv_p[e["uav"]][kind[e["type"]]] += 1
            virt[kind[e["type"]]].append(e.get("delay_ms", 0.0))
            if "lat_wall_ms" in e:
                wall[kind[e["type"]]].append(e["lat_wall_ms"])
        elif ev == "drop":
            drops[e.get("cause", "?")] += 1
        elif ev == "ctrl":
            key = f"{e.get('dir')} {e.get('op')}"
            ctrl[key]["messages"] += 1
            ctrl[key]["bytes"] += int(e.get("bytes", 0))
    t_pk = Table("radio packets and bytes per UAV (sent: init / iteration; received)",
                 ["uav", "init sent", "iter sent", "init bytes", "iter bytes", "init recv", "iter recv"])
    for i in range(1, n + 1):
        t_pk.rows.append([i, sent_p[i]["init"], sent_p[i]["iteration"], sent_b[i]["init"], sent_b[i]["iteration"],
                          recv_p[i]["init"], recv_p[i]["iteration"]])
    t_pk.rows.append(["total", *[sum(c[k] for c in d.values()) for d, k in (
        (sent_p, "init"), (sent_p, "iteration"), (sent_b, "init"), (sent_b, "iteration"),
        (recv_p, "init"), (recv_p, "iteration"))]])
    t_lat = Table("per-message latency (ms)", ["clock / type", "n", "p50", "p90", "p99", "max"])
    for k in ("init", "iteration"):
        t_lat.rows.append([f"virtual {k}", *_pct(virt[k])])
        t_lat.rows.append([f"wall {k}", *_pct(wall[k])])
    t_drop = Table("radio drops by cause (at receivers)", ["cause", "count"],
                   [[c, v] for c, v in sorted(drops.items())] or [["none", 0]])
    t_ctrl = Table("control plane (kept apart from the radio cost)", ["direction op", "messages", "bytes"],
                   [[k, v["messages"], v["bytes"]] for k, v in sorted(ctrl.items())] or [["none traced", 0, 0]])
    t_conv = Table("convergence per round", ["round", "phase", "rmse_t (m)", "rmse_r eq.15 (deg)", "virtual (ms)"],
                   [[r["round"], r.get("phase", "-"), f"{r['rmse_t_m']:.4f}", f"{r['rmse_r_deg']:.4f}",
                     f"{r['virtual_time_ms']:.1f}"] for r in summary.get("per_round", [])])
    t_sum = Table("run", ["figure", "value"], [
        *accuracy_rows(summary),
        ["determined / initialised / all", f"{summary.get('n_determined', '-')} / "
                                           f"{summary.get('n_initialised', '-')} / {summary['n_uavs']}"],
        ["executor / scheme / model", f"{summary.get('executor')} / {summary['scheme']} / {summary['model']}"],
        ["converged / rounds", f"{summary['converged']} / {summary['rounds']}"],
        ["virtual time (ms) / wall (s)", f"{summary['virtual_time_ms']:.1f} / {summary['wall_time_s']:.2f}"],
    ], notes=coverage_notes(summary))
    if "radio" in summary:
        # the communication cost of the whole run: LTI's Init_cmds beside the iterations
        r, b = summary["radio"], summary["bytes"]
        t_sum.rows.append(["per UAV: init B / air ms; iteration B / air ms",
                           f"{b['init_per_uav_mean']:.0f} / {r['init_air_ms_per_uav_mean']:.1f}; "
                           f"{b['iteration_per_uav_mean']:.0f} / {r['iteration_air_ms_per_uav_mean']:.1f}"])
        t_sum.rows.append(["LTI virtual time (ms)", f"{summary.get('lti_virtual_time_ms', 0.0):.1f}"])
    tr = summary.get("tracker")
    if tr and "mean_error_m" in tr:
        # the range-only formation estimate (2018 paper, WCKF) beside the 6-DOF one above
        t_sum.rows.append(["range-only tracker: mean / rms error (m), UAVs, steps",
                           f"{tr['mean_error_m']:.3f} / {tr['rmse_m']:.3f}, {tr['n_uavs']}, {tr['steps']}"])
    return [t_sum, t_pk, t_lat, t_drop, t_ctrl, t_conv]


def _plots(run: Path, summary: dict, truth: dict, events: list[dict]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = run / "report"
    out.mkdir(exist_ok=True)
    paths = []
    pr = summary.get("per_round", [])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    if pr:
        ax[0].plot([r["round"] for r in pr], [r["rmse_t_m"] for r in pr], "o-")
        ax[1].plot([r["round"] for r in pr], [r["rmse_r_deg"] for r in pr], "o-", color="C1")
    ax[0].set(xlabel="round", ylabel="translation RMSE (m)", title="convergence (eq. 14)")
    ax[1].set(xlabel="round", ylabel="rotation RMSE (deg)", title="convergence (eq. 15)")
    fig.tight_layout()
    paths.append(out / "convergence.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    n = int(summary["n_uavs"])
    init = np.zeros(n)
    it = np.zeros(n)
    for e in events:
        if e.get("ev") == "sent":
            (init if e["type"] == "init" else it)[e["uav"] - 1] += 1
    fig, ax = plt.subplots(figsize=(max(6, n * 0.25), 4))
    x = np.arange(1, n + 1)
    ax.bar(x, init, label="init (Init_cmd)")
    ax.bar(x, it, bottom=init, label="iteration (StateRefresh_cmd)")
    ax.set(xlabel="UAV", ylabel="radio packets sent", title="packets per UAV (Fig. 12)")
    ax.legend()
    fig.tight_layout()
    paths.append(out / "packets_per_uav.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    poses = (truth.get("periods") or [{}])[-1].get("poses", {})     # the period the final states are of
    if poses:
        layers = summary.get("layers", {})
        est = summary.get("states", {})
        fig, ax = plt.subplots(1, 2, figsize=(11, 5), sharex=True, sharey=True)
        ids = sorted(poses, key=int)
        pt = np.array([poses[k]["t"] for k in ids])
        col = [layers.get(k, 0) for k in ids]
        for a, title, pts in ((ax[0], "truth (colour = layer)", pt),
                              (ax[1], "estimate (x) over truth (o)", pt)):
            sc = a.scatter(pts[:, 0], pts[:, 1], c=col, cmap="viridis", s=50, vmin=0)
            for k, p in zip(ids, pts):
                a.annotate(k, p[:2], fontsize=7, xytext=(3, 3), textcoords="offset points")
            a.set(title=title, xlabel="x (m, UAV 1 frame)", ylabel="y (m)")
            a.set_aspect("equal", adjustable="box")
        pe = np.array([est[k]["t"] for k in ids if k in est]) if est else np.zeros((0, 3))
        if len(pe):
            ax[1].scatter(pe[:, 0], pe[:, 1], marker="x", color="red", s=40)
        fig.colorbar(sc, ax=ax, label="layer (hops from UAV 1)")
        paths.append(out / "topology.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)

    wall = [e["lat_wall_ms"] for e in events if e.get("ev") == "recv" and "lat_wall_ms" in e]
    virt = [e.get("delay_ms", 0.0) for e in events if e.get("ev") == "recv"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    if virt:
        ax[0].hist(virt, bins=40)
    if wall:
        ax[1].hist(wall, bins=40, color="C1")
    ax[0].set(xlabel="virtual latency (ms)", ylabel="messages", title="latency + air time (virtual)")
    ax[1].set(xlabel="wall latency (ms)", title="wall (swarm runs only)")
    fig.tight_layout()
    paths.append(out / "latency.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def load_compare(run: Path) -> dict[str, dict]:
    """The summaries of a ``uavrel sim --compare`` directory, by configuration name."""
    try:
        results = json.loads((Path(run) / "compare.json").read_text())
    except ValueError as exc:
        raise ReportError(f"{run}: unreadable compare.json ({exc})") from None
    if not isinstance(results, dict) or not all(isinstance(v, dict) for v in results.values()):
        raise ReportError(f"{run}: compare.json is not a mapping of configuration name to summary")
    return results


def _pair(a: dict) -> str:
    """translation / rotation RMSE in one cell."""
    return f"{fmt3(a.get('rmse_t_m'))}/{fmt3(a.get('rmse_r_deg'))}" if a else "-"


def compare_table(results: dict[str, dict]) -> Table:
    """One row per configuration: accuracy, rounds, time and radio cost side by side (Table II).
    The first figures are the RMSE over all UAVs, then over the determined and the well-determined
    ones (their counts in the header, or in the cells where the configurations differ).
    ``uavrel sim --compare`` prints it, and ``uavrel report`` on the directory it wrote."""
    c = results.get("centralized")
    first = next(iter(results.values()), {})
    clock = first.get("compute_clock", "measured")
    lti = {round(s.get("lti_virtual_time_ms", 0.0), 1) for s in results.values()}
    groups = [("rmse_all", "all", "UAVs"), ("rmse_determined", "determined", ""),
              ("rmse_well_determined", "well-det.", "")]
    counts = {key: {_acc(s, key).get("n") for s in results.values()} for key, _, _ in groups}
    heads = []
    for key, label, unit in groups:
        n = counts[key]
        if len(n) > 1:
            label = f"{label} (n)"
        elif n and n != {None}:
            label = f"{label} {next(iter(n))}{' ' + unit if unit else ''}"
        heads.append(f"{label}\nt m/R°")
    sync = any(s["packets"].get("sync_per_uav_mean", 0.0) for s in results.values())
    lti_text = (f"LTI {min(lti):.1f} ms" + (f" to {max(lti):.1f} ms" if len(lti) > 1 else "") + "; ") if lti else ""
    t = Table(f"schemes and models on identical measurements: RMSE translation (m) / rotation (deg, eq. 15); "
              f"virtual times after LTI ({lti_text}{clock} compute)",
              ["method", *heads, "rounds", "iter\nvirt ms", "×cent\nt/R", "to cent\nt m",
               "pk/UAV\ninit/iter", *(["sync\npk/UAV"] if sync else []), "iter\nB/UAV", "init\nB/UAV",
               "init air\nms/UAV", "LTI\nvirt ms", "conv"],
              compact=True)
    for name, s in results.items():
        rt = s["rmse_t_m"] / c["rmse_t_m"] if c and c["rmse_t_m"] else None
        rr = s["rmse_r_deg"] / c["rmse_r_deg"] if c and c["rmse_r_deg"] else None
        dc = s.get("distance_to_centralized", {}).get("rmse_t_m", 0.0)
        accs = []
        for key, _, _ in groups:
            a = _acc(s, key)
            accs.append(_pair(a) + ("" if len(counts[key]) == 1 else f" ({a.get('n')})"))
        pk = s["packets"]
        row = [name, *accs, s["rounds"], fmt(s["iteration_virtual_time_ms"], 1),
               f"{fmt(rt, 2)}/{fmt(rr, 2)}", fmt3(dc),
               f"{fmt(pk['init_per_uav_mean'], 2)}/{fmt3(pk['iteration_per_uav_mean'])}",
               *([fmt(pk.get("sync_per_uav_mean", 0.0), 2)] if sync else []),
               fmt(s["bytes"]["iteration_per_uav_mean"], 0), fmt(s["bytes"]["init_per_uav_mean"], 0),
               fmt(s.get("radio", {}).get("init_air_ms_per_uav_mean"), 1), fmt(s.get("lti_virtual_time_ms"), 1),
               "yes" if s["converged"] else "no"]
        t.rows.append(row)
    # the measurements are the same for every configuration: the reference run's undetermined UAVs
    t.notes = coverage_notes(c or first) if results else []
    return t


def _compare_plot(run: Path, results: dict[str, dict]) -> Path:
    """RMSE against iteration-phase virtual time for every configuration (paper Fig. 9): where a
    scheme gets to, and when it stops, on one clock. Each line ends at the run's stop (marker)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = run / "report"
    out.mkdir(exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    colours = {"sequential": "C0", "parallel": "C1", "ripple": "C2"}
    lti = next((s.get("rmse_lti") for s in results.values() if s.get("rmse_lti")), None)
    for k, (name, s) in enumerate(results.items()):
        if s["scheme"] == "centralized":
            for a, key in zip(ax, ("rmse_t_m", "rmse_r_deg")):
                a.axhline(s[key], color="k", ls="--", lw=1,
                          label=f"centralized ({s['iteration_virtual_time_ms']:.0f} ms after LTI)")
            continue
        rows = [r for r in s.get("per_round", []) if r["virtual_time_ms"] > s["lti_virtual_time_ms"]]
        if not rows:
            continue
        x = [r["virtual_time_ms"] - s["lti_virtual_time_ms"] for r in rows]
        style = dict(color=colours.get(s["scheme"], f"C{3 + k % 7}"), ls="-" if s["model"] == "pbm" else ":",
                     marker="o", ms=3, markevery=[len(x) - 1], label=name)
        ax[0].plot(x, [r["rmse_t_m"] for r in rows], **style)
        ax[1].plot(x, [r["rmse_r_deg"] for r in rows], **style)
    for a, key, unit in ((ax[0], "rmse_t_m", "translation RMSE (m)"), (ax[1], "rmse_r_deg", "rotation RMSE (deg)")):
        if lti:
            a.axhline(lti[key], color="grey", ls=":", lw=1, label="LTI start")
        a.set(xscale="log", xlabel="iteration virtual time (ms)", ylabel=unit)
    ax[0].set_title("convergence against virtual time (Fig. 9)")
    ax[1].legend(fontsize=7, loc="best")
    fig.tight_layout()
    path = out / "convergence_compare.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def make_report(run_dir: Path, plots: bool = True) -> Report:
    """Tables (returned) and PNG plots (written to RUN_DIR/report/).

    A ``uavrel sim --compare`` directory gets the side-by-side table and the schemes'
    convergence against virtual time on one plot; each configuration's own directory inside
    it can be reported on by itself.
    """
    run = Path(run_dir)
    if run.exists() and not run.is_dir():
        raise ReportError(f"{run}: a file, not a run directory (the folder `uavrel sim` or `swarm up` printed)")
    if not run.is_dir():
        raise ReportError(f"{run}: no such run directory")
    if not (run / "summary.json").exists() and (run / "compare.json").exists():
        results = load_compare(run)
        try:
            tables = [compare_table(results)]
            paths = [_compare_plot(run, results)] if plots else []
        except (KeyError, TypeError) as exc:
            raise ReportError(f"{run}: compare.json lacks a field the report needs ({exc})") from None
        return Report(run, tables, paths)
    summary, truth, events = load(run)
    try:
        tables = build_tables(summary, events)
    except (KeyError, TypeError) as exc:
        raise ReportError(f"{run}: summary.json lacks a field the report needs ({exc})") from None
    paths = _plots(run, summary, truth, events) if plots else []
    if plots and summary.get("periods"):        # an online run (uavrel/period_plot.py)
        from uavrel.period_plot import plot_periods

        paths.append(plot_periods(run / "report", summary["periods"]))
    return Report(run, tables, paths)
