"""``uavrel report RUN_DIR``: what a run estimated, what it cost and how it converged, as tables
and PNG plots.

Reads any run directory (``uavrel sim`` or ``uavrel swarm up``): ``summary.json``,
``truth.json`` and the JSONL traces. Tables:

* the run's figures (:func:`run_table`, the table ``sim`` and ``swarm up`` print too): the error
  over all UAVs first, radio cost, message latency, drops, virtual and wall time;
* radio packets and bytes per UAV per phase (init vs iteration), sent and received;
* per-message latency: virtual (link latency + air time) and, for a swarm, wall (receive time
  minus the envelope's wall send time, one host clock);
* drops by cause; control-plane traffic, kept apart from the radio cost;
* the convergence per round (RMSE with virtual time);
* for a ``--compare`` directory: every configuration side by side (:func:`compare_table`).

An interrupted swarm's directory has no ``summary.json``: its tables come from what the trace
holds (:mod:`uavrel.partial`), marked partial. Plots (:mod:`uavrel.plots`) go to
``RUN_DIR/report/``: ``convergence.png``, ``packets_per_uav.png``, ``topology.png`` (top and
side views, coloured by layer, estimates over truth) and ``latency.png``; a compare directory
gets ``convergence_compare.png`` (paper Fig. 9). :func:`make_report` returns the tables; the CLI
prints them. The words the tables keep from the papers are explained in docs/GLOSSARY.md.
"""

from __future__ import annotations

import json
from array import array
import logging
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uavrel.summary import PHASE_OF_TYPE as _PHASE_OF_TYPE
from uavrel.trace import loads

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


#: The trace records a finished run's report reads (packets, receptions and their latencies,
#: drops, the control plane); the rest of a long run's records are not decoded.
REPORT_KINDS = frozenset({"sent", "recv", "drop", "ctrl"})


class RunEvents:
    """A run directory's trace records, each tagged with its file (``_file``), decoded one at a
    time every time they are iterated, so that a report keeps what it counts and never the records
    themselves: a long run's traces hold tens of millions of records (DGS at 100 UAVs: 34 M,
    3.7 GB), more than the machine's memory as dicts. With ``kinds`` only the records of those
    kinds are decoded (a trace line starts with its kind); a line cut by a kill is skipped."""

    def __init__(self, run: Path, kinds: frozenset[str] | None = None) -> None:
        self.files = sorted((Path(run) / "trace").glob("*.jsonl"))
        self.heads = None if kinds is None else tuple(f'{{"ev":"{k}",'.encode() for k in sorted(kinds))
        #: :func:`latencies` of these records, kept after the first pass (the tables and the plot
        #: of one report all read them, and a finished run's records do not change)
        self.latency_cache: dict[tuple[str, str], array] | None = None
        self.run, self.kinds = Path(run), kinds

    def only(self, kinds: frozenset[str]) -> "RunEvents":
        """The same run's records of ``kinds`` only (within this reader's own kinds, if it has any)."""
        return RunEvents(self.run, kinds if self.kinds is None else kinds & self.kinds)

    def __iter__(self):
        for p in self.files:
            with open(p, "rb") as f:
                for raw in f:
                    if self.heads is not None and not raw.startswith(self.heads):
                        continue
                    try:
                        rec = loads(raw)
                    except ValueError:
                        try:              # an integer beyond 64 bits, which orjson refuses
                            rec = json.loads(raw)
                        except ValueError:
                            continue      # a line cut by a kill
                    if isinstance(rec, dict):
                        rec.setdefault("_file", p.stem)
                        yield rec


def _events(run: Path) -> list[dict]:
    """Every trace record of a run directory, as one list (for looking at a small run)."""
    return list(RunEvents(run))


def _pct(v: Sequence[float]) -> list[str]:
    """count, p50, p95, p99, max of a sequence of latencies."""
    if not len(v):
        return ["0", "-", "-", "-", "-"]
    a = np.asarray(v, dtype=float)
    return [str(len(a))] + [f"{np.percentile(a, q):.3f}" for q in (50, 95, 99)] + [f"{a.max():.3f}"]


def load(run: Path) -> tuple[dict, dict, RunEvents]:
    run = Path(run)
    if not (run / "summary.json").exists():
        raise ReportError(f"{run}: no summary.json and no trace/ (not a run directory)")
    try:
        summary = json.loads((run / "summary.json").read_text())
        truth = json.loads((run / "truth.json").read_text()) if (run / "truth.json").exists() else {}
    except ValueError as exc:
        raise ReportError(f"{run}: unreadable summary.json / truth.json ({exc})") from None
    return summary, truth, RunEvents(run, REPORT_KINDS)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text()) if path.exists() else {}
    except ValueError as exc:
        raise ReportError(f"{path}: unreadable ({exc})") from None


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


#: Undetermined UAVs listed by name under a table; the rest are counted.
MAX_UNDETERMINED_LINES = 10

#: Under every run table: where the terms it keeps from the papers are explained.
GLOSSARY_NOTE = "terms (LTI, determined, layers, NBM/PBM, eq. 15, ...): docs/GLOSSARY.md"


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


def step_notes(s: dict, name: str | None = None) -> list[str]:
    """One line when ASAPP's constant step exceeded the bound its convergence theorem needs on some
    UAVs (summary key ``asapp_step_over_bound``, uavrel/experiment.py): the run may have diverged."""
    b = s.get("asapp_step_over_bound")
    if not b:
        return []
    who = f"{name}: " if name else ""
    return [f"warning: {who}ASAPP's step x Lipschitz bound is {b['min_ratio']:.3g}-{b['max_ratio']:.3g} > 1 on "
            f"{b['uavs']} of {b['of']} UAVs (largest at UAV {b['uav_max']}): it may diverge; "
            "estimation.asapp_step_rule=lipschitz caps the step at 1/L"]


#: Drop causes in words (a receiver's ``drop`` record, net/link.py and runtime/agent.py).
DROP_CAUSES = {
    "out_of_range": "heard from beyond radio range",
    "loss": "lost on the link (random loss)",
    "malformed": "malformed",
    "ctrl_malformed": "malformed control message",
    "foreign_key": "on a key of another run",
    "spoofed": "with a forged sender",
    "unknown_src": "from an unknown sender",
    "transport": "transport error",
    "internal_error": "internal error",
}


def drop_words(cause: str) -> str:
    """A drop cause as a swarm engineer says it (unknown causes: underscores become spaces)."""
    return DROP_CAUSES.get(cause, cause.replace("_", " "))


def latencies(events: list[dict]) -> dict[tuple[str, str], array]:
    """Per-message latencies (ms) by (clock, phase): ``virtual`` is the link model's latency plus
    air time (both executors); ``wall`` is receive minus send on the host clock (``lat_wall_ms``,
    measured by swarm agents; the in-process executor writes 0 and is left out by the callers).

    Each is a packed array of doubles (8 bytes per message, a list of floats takes about 32):
    a 500-UAV run receives millions of messages."""
    if isinstance(events, RunEvents) and events.latency_cache is not None:
        return events.latency_cache
    out: dict[tuple[str, str], array] = defaultdict(lambda: array("d"))
    for e in events:
        if e.get("ev") == "recv" and e.get("type") in _PHASE_OF_TYPE:
            k = _PHASE_OF_TYPE[e["type"]]
            out[("virtual", k)].append(float(e.get("delay_ms", 0.0)))
            if "lat_wall_ms" in e:
                out[("wall", k)].append(float(e["lat_wall_ms"]))
    if isinstance(events, RunEvents):
        events.latency_cache = out
    return out


def has_wall_clock(summary: dict) -> bool:
    """Whether a run's wall latencies were measured (a swarm's processes stamp them; the
    in-process executor has one clock and no transport, so it records none)."""
    return summary.get("executor") != "sim"


def _p50_p95(v: Sequence[float]) -> str:
    a = np.asarray(v, dtype=float)
    return f"{fmt3(float(np.percentile(a, 50)))} / {fmt3(float(np.percentile(a, 95)))} ms"


def latency_rows(events: list[dict], wall: bool) -> list[list[str]]:
    """p50 / p95 of the per-message latencies, virtual and (``wall``) wall-clock, per phase."""
    lat, rows = latencies(events), []
    for clock, label in (("virtual", "message latency"), ("wall", "wall-clock latency")):
        if clock == "wall" and not wall:
            continue
        for k in ("init", "iteration"):
            if lat.get((clock, k)):
                rows.append([f"{label}, {'init' if k == 'init' else 'iterations'}: p50 / p95",
                             _p50_p95(lat[(clock, k)])])
    return rows


def _ms(x: float | None) -> str:
    return f"{fmt(x, 1)} ms"


def _err(a: dict) -> str:
    return f"{fmt(a.get('rmse_t_m'))} m / {fmt(a.get('rmse_r_deg'))}°" if a else "-"


def run_title(s: dict) -> str:
    """What the run estimated, with which scheme, on how many UAVs."""
    how = s["scheme"] if s["scheme"] == "centralized" else f"{s['scheme']}-{s['model']}"
    if s.get("variant"):
        how += f" ({s['variant']})"
    return (f"{s.get('executor', 'sim')} run, {how}, {s['n_uavs']} UAVs, seed {s['seed']}: "
            f"each UAV's 6-DOF pose (position and attitude) in UAV 1's body frame")


def accuracy_rows(s: dict) -> list[list[str]]:
    """The headline of a run: the error over all UAVs first (position m / attitude deg, RMSE,
    eq. 14-15), then over the determined and the well-determined UAVs where those are fewer (a
    group with the same UAVs as the one above it would repeat its numbers)."""
    all_, det, well = _acc(s, "rmse_all"), _acc(s, "rmse_determined"), _acc(s, "rmse_well_determined")
    rows = [[f"error over {all_uavs_label(s)}: position / attitude", _err(all_)]]
    shown = all_.get("n", s["n_uavs"])
    for label, a in (("determined", det), ("well-determined", well)):
        n = a.get("n") if a else None
        if a and n is not None and n != shown:
            rows.append([f"error over the {n} {label} UAVs", _err(a)])
            shown = n
    return rows


def run_table(s: dict, events: list[dict] | None = None) -> Table:
    """One run's figures in a swarm engineer's words, two columns that fit 80 terminal columns:
    accuracy first, then which UAVs the measurements pin, convergence, radio cost, message
    latency (from the trace, when given), drops, virtual and wall time, the measurement graph.
    Paper terms that stay (LTI, determined, layers, eq. 15) are explained in docs/GLOSSARY.md."""
    rows = accuracy_rows(s)
    geo = _acc(s, "rmse_all").get("rmse_r_geodesic_deg")
    if geo is not None:
        rows.insert(1, ["  the same attitude error as one angle (geodesic)", f"{fmt(geo)}°"])
    if "distance_to_centralized" in s:
        rows.append(["distance to the centralized solution", _err(s["distance_to_centralized"])])
    n = s["n_uavs"]
    rows.append(["UAVs determined / initialised (LTI) / all",
                 f"{s.get('n_determined', '-')} / {s.get('n_initialised', '-')} / {n}"])
    rows.append(["converged", f"{'yes' if s['converged'] else 'no'}, after {s['rounds']} rounds"])
    pk, by = s["packets"], s["bytes"]
    rows.append(["radio packets sent per UAV: init / iterations",
                 f"{fmt(pk['init_per_uav_mean'], 2)} / {fmt(pk['iteration_per_uav_mean'], 2)}"])
    if pk.get("sync_per_uav_mean"):
        rows.append(["  of the iteration packets, round sync", fmt(pk["sync_per_uav_mean"], 2)])
    rows.append(["radio bytes sent per UAV: init / iterations",
                 f"{fmt(by['init_per_uav_mean'], 0)} B / {fmt(by['iteration_per_uav_mean'], 0)} B"])
    if "radio" in s:
        r = s["radio"]
        rows.append(["air time per UAV: init / iterations",
                     f"{_ms(r.get('init_air_ms_per_uav_mean'))} / {_ms(r.get('iteration_air_ms_per_uav_mean'))}"])
    if events is not None:
        rows += latency_rows(events, has_wall_clock(s))
    drops = s.get("drops") or {}
    if not drops:
        rows.append(["packets dropped at receivers", "none"])
    for cause, count in sorted(drops.items()):
        rows.append([f"dropped: {drop_words(cause)}", str(count)])
    clock = s.get("compute_clock", "measured")
    rows.append([f"virtual time ({clock} compute): LTI + iterations",
                 f"{fmt(s['lti_virtual_time_ms'], 1)} + {fmt(s['iteration_virtual_time_ms'], 1)} ms"])
    rows.append(["virtual time, total", _ms(s["virtual_time_ms"])])
    if "iteration_virtual_time_paper_ms" in s:
        paper = s.get("time_accounting", "physical") != "paper"
        key = "iteration_virtual_time_paper_ms" if paper else "iteration_virtual_time_physical_ms"
        rows.append([f"iterations {'on the paper time model (V-C)' if paper else 'on the physical clock'}",
                     _ms(s[key])])
    rows.append(["wall-clock time of the run", f"{fmt(s['wall_time_s'], 2)} s"])
    if "edges" in s:
        e = s["edges"]
        # the paper's schemes: each UAV's local graph (NBM/PBM, Table I); DGS and ASAPP keep none
        # and count the measurements touching the UAV (schemes/assembly.node_edges)
        where = "touching each UAV" if s.get("scheme") in ("dgs", "asapp") else "per UAV"
        rows.append([f"measurements {where}: range / detect / view",
                     " / ".join(fmt(e.get(k), 2) for k in ("distance", "detection", "common_view"))])
    if "n_layers" in s:
        rows.append(["layers (LTI hops from UAV 1)", str(s["n_layers"])])
    tr = s.get("tracker")
    if tr and "mean_error_m" in tr:
        # the range-only formation estimate (2018 paper, WCKF) beside the 6-DOF one above
        rows.append(["range-only tracker (WCKF): mean / RMS error",
                     f"{tr['mean_error_m']:.3f} m / {tr['rmse_m']:.3f} m"])
        rows.append(["range-only tracker: UAVs / steps", f"{tr['n_uavs']} / {tr['steps']}"])
    return Table(run_title(s), ["figure", "value"], rows,
                 notes=coverage_notes(s) + step_notes(s) + [GLOSSARY_NOTE])


def partial_table(s: dict, events: list[dict]) -> Table:
    """The head table of an interrupted run (uavrel/partial.py): how far it got and the figures
    its trace gives, over every UAV with an estimate (which ones the measurements determine
    needs the finished run)."""
    r = s["reached"]
    how = s["scheme"] if s["scheme"] == "centralized" else f"{s['scheme']}-{s['model']}"
    a = s["rmse_all"]
    rows = [["reached", f"phase {r['phase']} ({r['kind']}), round {r['round']}"],
            ["stopped by", s.get("stop_cause") or "-"],
            [f"error over the {a['n']} UAVs with an estimate", _err(a) if a["n"] else "-"]]
    if s.get("rmse_lti"):
        rows.append(["  the same UAVs after LTI (initialisation)", _err(s["rmse_lti"])])
    rows += [["UAVs registered / initialised / stopped",
              f"{s['n_registered']} / {s['n_initialised']} / {s['n_stopped']} of {s['n_uavs']}"]]
    pk, by = s["packets"], s["bytes"]
    rows.append(["radio packets sent per UAV: init / iterations",
                 f"{fmt(pk['init_per_uav_mean'], 2)} / {fmt(pk['iteration_per_uav_mean'], 2)}"])
    rows.append(["radio bytes sent per UAV: init / iterations",
                 f"{fmt(by['init_per_uav_mean'], 0)} B / {fmt(by['iteration_per_uav_mean'], 0)} B"])
    rows += latency_rows(events, True)
    for cause, count in sorted((s.get("drops") or {}).items()):
        rows.append([f"dropped: {drop_words(cause)}", str(count)])
    rows.append(["virtual time reached: LTI + iterations",
                 f"{fmt(s['lti_virtual_time_ms'], 1)} + {fmt(s['iteration_virtual_time_ms'], 1)} ms"])
    by_launcher = set(s.get("stopped_by_launcher") or {})      # the stop's own signals are no error
    bad = {k: v for k, v in (s.get("returncodes") or {}).items() if v not in (0, None) and k not in by_launcher}
    rows.append(["processes that failed on their own", ", ".join(f"{k} ({v})" for k, v in sorted(bad.items()))
                 or "none"])
    return Table(f"PARTIAL (interrupted, no summary.json): {s.get('executor', 'swarm')} run, {how}, "
                 f"{s['n_uavs']} UAVs, seed {s['seed']}: what the trace holds up to the stop", ["figure", "value"],
                 rows, notes=["partial: the figures cover the run up to its interruption; which UAVs the "
                              "measurements determine, the verdict and the distance to the centralized "
                              "solution need a finished run", GLOSSARY_NOTE])


def build_tables(summary: dict, events: list[dict]) -> list[Table]:
    """The run's figures (:func:`run_table`), then packets and bytes per UAV, latencies, drops,
    the control plane and the convergence per round."""
    n = int(summary["n_uavs"])
    sent_p: dict[int, Counter] = defaultdict(Counter)
    sent_b: dict[int, Counter] = defaultdict(Counter)
    recv_p: dict[int, Counter] = defaultdict(Counter)
    drops: Counter = Counter()
    ctrl: dict[str, Counter] = defaultdict(Counter)
    for e in events:
        ev = e.get("ev")
        phase = _PHASE_OF_TYPE.get(e.get("type"))
        if ev == "sent" and phase in ("init", "iteration"):
            sent_p[e["uav"]][phase] += 1
            sent_b[e["uav"]][phase] += e["bytes"]
        elif ev == "recv" and phase in ("init", "iteration"):
            recv_p[e["uav"]][phase] += 1
        elif ev == "drop":
            drops[e.get("cause", "?")] += 1
        elif ev == "ctrl":
            key = f"{e.get('dir')} {e.get('op')}"
            ctrl[key]["messages"] += 1
            ctrl[key]["bytes"] += int(e.get("bytes", 0))
    t_pk = Table("radio packets and bytes sent per UAV (init: LTI's Init_cmd; iterations: state "
                 "messages), and packets received",
                 ["UAV", "init sent", "iter sent", "init bytes", "iter bytes", "init recv", "iter recv"],
                 compact=True)
    for i in range(1, n + 1):
        t_pk.rows.append([i, sent_p[i]["init"], sent_p[i]["iteration"], sent_b[i]["init"], sent_b[i]["iteration"],
                          recv_p[i]["init"], recv_p[i]["iteration"]])
    t_pk.rows.append(["total", *[sum(c[k] for c in d.values()) for d, k in (
        (sent_p, "init"), (sent_p, "iteration"), (sent_b, "init"), (sent_b, "iteration"),
        (recv_p, "init"), (recv_p, "iteration"))]])
    lat = latencies(events)
    t_lat = Table("per-message latency (ms): virtual = link latency + air time"
                  + ("; wall = receive minus send, host clock" if has_wall_clock(summary) else
                     " (an in-process run has no wall-clock latency)"),
                  ["clock, phase", "messages", "p50", "p95", "p99", "max"])
    for clock in ("virtual", "wall"):
        if clock == "wall" and not has_wall_clock(summary):
            continue
        for k in ("init", "iteration"):
            t_lat.rows.append([f"{clock}, {'init' if k == 'init' else 'iterations'}", *_pct(lat[(clock, k)])])
    t_drop = Table("radio packets dropped at receivers, by cause", ["cause", "packets"],
                   [[drop_words(c), v] for c, v in sorted(drops.items())] or [["none", 0]])
    t_ctrl = Table("control plane: scheduler messages (not radio traffic)", ["direction, message", "messages", "bytes"],
                   [[k, v["messages"], v["bytes"]] for k, v in sorted(ctrl.items())] or [["none traced", 0, 0]])
    over = "every UAV with an estimate" if summary.get("partial") else "the determined UAVs"
    t_conv = Table(f"convergence per round (RMSE over {over})",
                   ["round", "phase", "position (m)", "attitude (deg)", "virtual time (ms)"],
                   [[r["round"], r.get("phase", "-"), f"{r['rmse_t_m']:.4f}", f"{r['rmse_r_deg']:.4f}",
                     f"{r['virtual_time_ms']:.1f}"] for r in summary.get("per_round", [])])
    head = partial_table(summary, events) if summary.get("partial") else run_table(summary, events)
    return [head, t_pk, t_lat, t_drop, t_ctrl, t_conv]


def _plots(run: Path, summary: dict, truth: dict, events: list[dict]) -> list[Path]:
    """The run's figures (uavrel/plots.py) in RUN_DIR/report/."""
    from uavrel import plots

    out = run / "report"
    out.mkdir(exist_ok=True)
    paths = [plots.convergence(out, summary), plots.packets_per_uav(out, summary, events)]
    poses = (truth.get("periods") or [{}])[-1].get("poses", {})     # the period the final states are of
    if poses:
        paths.append(plots.topology(out, summary, poses))
    paths.append(plots.latency(out, latencies(events), has_wall_clock(summary)))
    if summary.get("periods"):                  # an online run
        paths.append(plots.periods(out, summary["periods"]))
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
    ones where those are fewer (their counts in the header, or in the cells where the
    configurations differ); the terminal prints it in parts that fit its width.
    ``uavrel sim --compare`` prints it, and ``uavrel report`` on the directory it wrote."""
    c = results.get("centralized")
    first = next(iter(results.values()), {})
    clock = first.get("compute_clock", "measured")
    lti = {round(s.get("lti_virtual_time_ms", 0.0), 1) for s in results.values()}
    groups = [("rmse_all", "all", "UAVs"), ("rmse_determined", "determined", ""),
              ("rmse_well_determined", "well-det.", "")]

    def n_of(s: dict, key: str):
        return _acc(s, key).get("n")
    # a group with the same UAVs as the group before it in every configuration repeats its figures
    groups = [g for k, g in enumerate(groups)
              if k == 0 or any(n_of(s, g[0]) != n_of(s, groups[k - 1][0]) for s in results.values())]
    counts = {key: {n_of(s, key) for s in results.values()} for key, _, _ in groups}
    heads = []
    for key, label, unit in groups:
        n = counts[key]
        if len(n) > 1:
            label = f"{label} (n)"
        elif n and n != {None}:
            label = f"{label} {next(iter(n))}{' ' + unit if unit else ''}"
        heads.append(f"{label}\npos m/att°")
    sync = any(s["packets"].get("sync_per_uav_mean", 0.0) for s in results.values())
    lti_text = (f"LTI {min(lti):.1f} ms" + (f" to {max(lti):.1f} ms" if len(lti) > 1 else "") + "; ") if lti else ""
    t = Table(f"schemes and models on identical measurements: RMSE of position (m) / attitude (deg, eq. 15); "
              f"virtual times after LTI ({lti_text}{clock} compute)",
              ["method", *heads, "rounds", "iter\nvirt ms", "×cent\npos/att", "to cent\npos m",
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
    t.notes = (coverage_notes(c or first) if results else []) + [
        line for name, s in results.items() for line in step_notes(s, name)] + [
        "×cent: RMSE over that of the centralized solve; to cent: RMSE distance to the centralized "
        "solution; pk, B: radio packets, bytes sent per UAV; init air: air time of LTI's Init_cmd", GLOSSARY_NOTE]
    return t


def _compare_plot(run: Path, results: dict[str, dict]) -> Path:
    """Every configuration's convergence against virtual time on one figure (paper Fig. 9)."""
    from uavrel import plots

    out = run / "report"
    out.mkdir(exist_ok=True)
    return plots.convergence_compare(out, results)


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
    if not (run / "summary.json").exists() and (run / "trace").is_dir():
        from uavrel.partial import PartialRunError, partial_summary

        truth = _read_json(run / "truth.json")
        events = RunEvents(run)      # every kind: the partial summary reads states and phases too
        try:
            summary = partial_summary(run, truth, events)
        except PartialRunError as exc:
            raise ReportError(str(exc)) from None
    else:
        summary, truth, events = load(run)
    try:
        tables = build_tables(summary, events)
    except (KeyError, TypeError) as exc:
        raise ReportError(f"{run}: summary.json lacks a field the report needs ({exc})") from None
    paths = _plots(run, summary, truth, events) if plots else []
    return Report(run, tables, paths)
