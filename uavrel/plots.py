"""The PNG plots of ``uavrel report``, drawn for a reader who has not read the papers.

Every axis has its quantity and unit, integer quantities (UAV ids, rounds, layers) get integer
ticks, every panel has a legend in plain words (message types are named by what they carry,
not by their identifiers in the paper), and the titles say what is shown. Paper references stay
in a title's second line where a figure reproduces one. Positions are in UAV 1's body frame
(FLU: x forward, y left, z up), the frame the estimates are in.

Each function draws one figure from a run's summary (and trace events) and returns its path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from uavrel.summary import PHASE_OF_TYPE


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _integer_axis(axis, values: list[int] | None = None, every_up_to: int = 30) -> None:
    """Integer ticks; each value its own tick when there are few."""
    from matplotlib.ticker import MaxNLocator

    if values is not None and 0 < len(values) <= every_up_to:
        axis.set_ticks(sorted(set(values)))
    else:
        axis.set_major_locator(MaxNLocator(integer=True))


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return path


def convergence(out: Path, summary: Mapping) -> Path:
    """Position and attitude RMSE after each round, from the LTI initialisation (round 0) on."""
    plt = _plt()
    pr = list(summary.get("per_round", []))
    lti = summary.get("rmse_lti") or {}
    n = (summary.get("rmse_determined") or {}).get("n", summary.get("n_determined"))
    partial = bool(summary.get("partial"))
    over = f"the {n} UAVs with an estimate" if partial else f"the {n} determined UAVs"
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
    for a, key, what, unit, colour in ((ax[0], "rmse_t_m", "position", "m", "C0"),
                                       (ax[1], "rmse_r_deg", "attitude", "deg", "C1")):
        rounds = [r["round"] for r in pr]
        vals = [r[key] for r in pr]
        if lti.get(key) is not None:
            rounds, vals = [0, *rounds], [lti[key], *vals]
        a.plot(rounds, vals, "o-", color=colour, label=f"RMSE over {over}")
        if lti.get(key) is not None:
            a.plot([0], [lti[key]], "s", color="grey", ms=8, label="round 0: after LTI (initialisation)")
        a.set(xlabel="round (iterations of the local solves)", ylabel=f"{what} RMSE ({unit})",
              title=f"{what} error after each round")
        _integer_axis(a.xaxis, rounds)
        a.ticklabel_format(axis="y", useOffset=False)
        a.legend(fontsize=8, loc="best")
    fig.suptitle(f"{summary['scheme']}-{summary['model']}: how the estimate improves, round by round"
                 + (" (partial run: up to its interruption)" if partial else ""), fontsize=11)
    fig.tight_layout()
    return _save(fig, out / "convergence.png")


#: Radio message kinds (summary.PHASE_OF_TYPE's phases) in words, in stacking order.
MESSAGE_WORDS = {"init": "initialisation message (LTI: pose, measurements, image features)",
                 "fix": "LTI frame fix",
                 "iteration": "state update (new pose estimate, each round)"}


def packets_per_uav(out: Path, summary: Mapping, events: list[dict]) -> Path:
    """Radio packets each UAV sent, stacked by what they carried (paper Fig. 12)."""
    plt = _plt()
    n = int(summary["n_uavs"])
    counts = {k: np.zeros(n) for k in MESSAGE_WORDS}
    for e in events:
        if e.get("ev") == "sent" and e.get("type") in PHASE_OF_TYPE and 1 <= e.get("uav", 0) <= n:
            counts[PHASE_OF_TYPE[e["type"]]][e["uav"] - 1] += 1
    fig, ax = plt.subplots(figsize=(max(6.5, n * 0.25), 4.2))
    x = np.arange(1, n + 1)
    bottom = np.zeros(n)
    for k, words in MESSAGE_WORDS.items():
        if counts[k].any() or k != "fix":
            ax.bar(x, counts[k], bottom=bottom, label=words)
            bottom += counts[k]
    ax.set(xlabel="UAV id", ylabel="radio packets sent", xlim=(0.4, n + 0.6),
           title="radio packets sent by each UAV, by what they carried (paper Fig. 12)")
    _integer_axis(ax.xaxis, list(x))
    _integer_axis(ax.yaxis)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_ylim(0, max(1.0, bottom.max()) * 1.3)     # room for the legend above the bars
    fig.tight_layout()
    return _save(fig, out / "packets_per_uav.png")


def topology(out: Path, summary: Mapping, truth_poses: Mapping[str, Mapping]) -> Path:
    """Where the UAVs are, from above (x-y) and from the side (x-z): true positions (circles)
    coloured by layer, estimates (crosses), a line from each truth to its estimate."""
    plt = _plt()
    ids = sorted(truth_poses, key=int)
    pt = np.array([truth_poses[k]["t"] for k in ids], dtype=float)
    est = summary.get("states", {})
    layers = summary.get("layers", {})
    lay = [int(layers.get(k, 0)) for k in ids]
    levels = sorted(set(lay))
    cmap = plt.get_cmap("viridis", max(2, len(levels)))
    colour = {v: cmap(i) for i, v in enumerate(levels)}
    fig, ax = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1, 1]})
    views = ((ax[0], 1, "y, left of UAV 1 (m)", "seen from above"),
             (ax[1], 2, "z, above UAV 1 (m)", "seen from the side"))
    for a, j, ylabel, view in views:
        for v in levels:
            sel = [i for i, L in enumerate(lay) if L == v]
            name = "no layer (not initialised)" if v == 0 else f"layer {v}" + (" (UAV 1, the reference)" if v == 1 else "")
            a.scatter(pt[sel, 0], pt[sel, j], s=60, color=colour[v], edgecolor="k", lw=0.5, label=f"true position, {name}")
        for k, p in zip(ids, pt):
            a.annotate(k, (p[0], p[j]), fontsize=7, xytext=(4, 4), textcoords="offset points")
            if k in est:
                e = est[k]["t"]
                a.plot([p[0], e[0]], [p[j], e[j]], color="red", lw=0.8)
        pe = np.array([est[k]["t"] for k in ids if k in est], dtype=float).reshape(-1, 3)
        if len(pe):
            a.scatter(pe[:, 0], pe[:, j], marker="x", color="red", s=40, label="estimate (line: its error)")
        a.set(xlabel="x, ahead of UAV 1 (m)", ylabel=ylabel, title=view)
        if j == 1:
            a.set_aspect("equal", adjustable="datalim")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7, loc="best")
    ax[1].legend(*ax[0].get_legend_handles_labels(), fontsize=7, loc="best")
    fig.suptitle("the formation in UAV 1's body frame: truth and estimate, coloured by layer "
                 "(LTI hops from UAV 1)", fontsize=11)
    fig.tight_layout()
    return _save(fig, out / "topology.png")


def _hist(a, by_phase: Mapping[str, Sequence[float]], log: bool) -> None:
    vals = np.concatenate([np.asarray(vs, dtype=float) for vs in by_phase.values()])
    lo, hi = float(vals.min()), float(vals.max())
    if log and lo > 0 and hi / lo > 20:
        from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

        bins = np.logspace(np.log10(lo * 0.9), np.log10(hi * 1.1), 40)
        a.set_xscale("log")
        a.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        a.xaxis.set_major_formatter(ScalarFormatter())
        a.xaxis.set_minor_formatter(NullFormatter())      # labels at 2, 3, ... x 10^k overlap
    else:
        bins = np.linspace(lo, hi if hi > lo else lo + 1.0, 40)
    for k, vs in by_phase.items():
        if len(vs):
            a.hist(np.asarray(vs, dtype=float), bins=bins, alpha=0.8, label=f"{MESSAGE_WORDS.get(k, k).split(' (')[0]}s ({len(vs)})")
    a.set_ylabel("messages received")
    _integer_axis(a.yaxis)
    a.legend(fontsize=8, loc="best")


def latency(out: Path, lat: Mapping[tuple[str, str], Sequence[float]], wall_measured: bool) -> Path:
    """Per-message latency histograms: virtual (link latency + air time, the emulated radio) and,
    for a swarm run, wall (receive minus send on the host clock); an in-process run has no wall
    latency, so its figure has the virtual panel alone."""
    plt = _plt()
    panels = [("virtual", "virtual latency: link latency + air time (ms)",
               "emulated radio: time from send to receive")]
    if wall_measured:
        panels.append(("wall", "wall-clock latency: receive minus send (ms)",
                       "real processes: time through Zenoh on this host"))
    fig, ax = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.2), squeeze=False)
    for a, (clock, xlabel, title) in zip(ax[0], panels):
        by_phase = {k: lat.get((clock, k), []) for k in ("init", "iteration")}
        if any(len(v) for v in by_phase.values()):
            _hist(a, by_phase, log=clock == "virtual")
        else:
            a.text(0.5, 0.5, "no messages received", ha="center", va="center", transform=a.transAxes)
            a.set_ylabel("messages received")
        a.set(xlabel=xlabel, title=title)
    fig.suptitle("how long a radio message takes, by kind of message", fontsize=11)
    fig.tight_layout()
    return _save(fig, out / "latency.png")


def convergence_compare(out: Path, results: Mapping[str, Mapping]) -> Path:
    """RMSE against iteration-phase virtual time for every configuration (paper Fig. 9): where a
    scheme gets to, and when it stops, on one clock. Each line ends at the run's stop (marker)."""
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(13, 5))
    colours = {"sequential": "C0", "parallel": "C1", "ripple": "C2"}
    lti = next((s.get("rmse_lti") for s in results.values() if s.get("rmse_lti")), None)
    for k, (name, s) in enumerate(results.items()):
        if s["scheme"] == "centralized":
            for a, key in zip(ax, ("rmse_t_m", "rmse_r_deg")):
                a.axhline(s[key], color="k", ls="--", lw=1,
                          label=f"centralized solve (one solver for all; {s['iteration_virtual_time_ms']:.0f} ms)")
            continue
        rows = [r for r in s.get("per_round", []) if r["virtual_time_ms"] > s["lti_virtual_time_ms"]]
        if not rows:
            continue
        x = [r["virtual_time_ms"] - s["lti_virtual_time_ms"] for r in rows]
        style = dict(color=colours.get(s["scheme"], f"C{3 + k % 7}"), ls="-" if s["model"] == "pbm" else ":",
                     marker="o", ms=3, markevery=[len(x) - 1], label=name)
        ax[0].plot(x, [r["rmse_t_m"] for r in rows], **style)
        ax[1].plot(x, [r["rmse_r_deg"] for r in rows], **style)
    for a, key, what, unit in ((ax[0], "rmse_t_m", "position", "m"), (ax[1], "rmse_r_deg", "attitude", "deg")):
        if lti:
            a.axhline(lti[key], color="grey", ls=":", lw=1,
                      label="after LTI initialisation: where every scheme starts")
        ys = [y for line in a.get_lines() for y in np.asarray(line.get_ydata(), dtype=float) if y > 0]
        wide = bool(ys) and max(ys) / min(ys) > 10      # a diverging scheme would flatten the others
        a.set(xscale="log", xlabel="virtual time since the end of LTI (ms, log scale)",
              ylabel=f"{what} RMSE over the determined UAVs ({unit}{', log scale' if wide else ''})",
              title=f"{what} error against time, per scheme", yscale="log" if wide else "linear")
        a.legend(fontsize=7, loc="best", title="solid: PBM, dotted: NBM; dot: stop", title_fontsize=7)
    fig.suptitle("how fast each scheme converges on the same measurements (paper Fig. 9)", fontsize=11)
    fig.tight_layout()
    return _save(fig, out / "convergence_compare.png")


def periods(out: Path, rows: list[Mapping]) -> Path:
    """An online run's periods (summary.json's ``periods``, uavrel/periods.py) against mission time
    (``period x motion.period_s``), three panels on one time axis: the error over all UAVs beside
    the period's centralized solution, the radio packets per UAV of the period, and its virtual time."""
    plt = _plt()
    t = [r["time_s"] for r in rows]
    fig, ax = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t, [r["rmse_all"]["rmse_t_m"] for r in rows], "o-", label="distributed estimate, all UAVs")
    ax[0].plot(t, [r["centralized_rmse_all"]["rmse_t_m"] for r in rows], "s--",
               label="centralized solve of the same period, all UAVs")
    ax[0].set(ylabel="position RMSE (m)", title="error in each period")
    ax[1].plot(t, [r["iteration_packets_per_uav_mean"] for r in rows], "o-",
               label="state updates (new pose estimate, each round)")
    ax[1].plot(t, [r["init_packets_per_uav_mean"] for r in rows], "s--",
               label="initialisation messages (measurements, image features)")
    ax[1].set(ylabel="radio packets per UAV", title="radio cost of each period")
    ax[2].plot(t, [r["iteration_virtual_time_ms"] for r in rows], "o-", label="iterations")
    ax[2].plot(t, [r["lti_virtual_time_ms"] for r in rows], "s--", label="initialisation (LTI)")
    ax[2].set(xlabel="mission time (s)", ylabel="virtual time (ms)", title="time each period takes (physical clock)")
    for a in ax:
        a.legend(fontsize=8)
    fig.suptitle("online estimation: one point per period")
    fig.tight_layout()
    return _save(fig, out / "periods.png")
