"""Terminal output of the CLI: progress display and results tables (rich)."""

from __future__ import annotations

from contextlib import contextmanager

from rich import box
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.padding import Padding
from rich.table import Table
from rich.text import Text

from uavrel.report import Table as ReportTable, accuracy_rows, compare_table, coverage_notes
from uavrel.report import fmt as _f

console = Console(width=None if Console().is_terminal else 200)


@contextmanager
def progress_display(enabled: bool = True):
    """Yields a callback(name, info) that shows phase, round, running nodes and virtual time."""
    if not enabled:
        yield None
        return
    with Progress(TextColumn("[bold]{task.fields[name]:<22}"), BarColumn(), TextColumn("{task.description}"),
                  TimeElapsedColumn(), console=Console(stderr=True), transient=True) as prog:
        tasks: dict[str, int] = {}

        def cb(name: str, d: dict) -> None:
            if name not in tasks:
                tasks[name] = prog.add_task("", total=d["n"], name=name)
            done = d["n"] - d["running"] if d["kind"] == "iterate" else 0
            prog.update(tasks[name], completed=done,
                        description=f"{d['kind']:<8} phase {d['phase']:>4} round {d['round']:>3} "
                                    f"running {d['running']:>3}/{d['n']} virtual {d['virtual_ms']:9.1f} ms")

        yield cb


def print_notes(lines: list[str]) -> None:
    """Lines under a table; a wrapped line keeps its indent."""
    for line in lines:
        body = line.lstrip(" ")
        console.print(Padding(Text(body), (0, 0, 0, len(line) - len(body)), expand=False), highlight=False)


def print_summary(s: dict) -> None:
    """A run's figures: the error over all UAVs first, then the determined and well-determined
    ones with their counts; under the table, the UAVs the measurements do not determine and why."""
    t = Table(title=f"{s['scheme']} {s['model'] if s['scheme'] != 'centralized' else ''} — {s['n_uavs']} UAVs, seed {s['seed']}")
    t.add_column("figure")
    t.add_column("value", justify="right")
    rows = [
        *[tuple(r) for r in accuracy_rows(s)],
        ("rotation RMSE geodesic (deg), determined UAVs", _f(s["rmse_r_geodesic_deg"])),
        ("determined / initialised / all", f"{s['n_determined']} / {s['n_initialised']} / {s['n_uavs']}"),
        ("converged", str(s["converged"])), ("rounds", str(s["rounds"])),
        (f"virtual time (ms, {s.get('compute_clock', 'measured')} compute): total / LTI",
         f"{_f(s['virtual_time_ms'], 1)} / {_f(s['lti_virtual_time_ms'], 1)}"),
        *([("iteration time (ms): physical clock / paper V-C accounting",
            f"{_f(s['iteration_virtual_time_physical_ms'], 1)} / {_f(s['iteration_virtual_time_paper_ms'], 1)}")]
          if "iteration_virtual_time_paper_ms" in s else []),
        ("wall time (s)", _f(s["wall_time_s"], 2)),
        ("packets per UAV: init / iteration", f"{_f(s['packets']['init_per_uav_mean'], 2)} / {_f(s['packets']['iteration_per_uav_mean'], 2)}"),
        ("bytes per UAV: init / iteration", f"{_f(s['bytes']['init_per_uav_mean'], 0)} / {_f(s['bytes']['iteration_per_uav_mean'], 0)}"),
        ("NBM/PBM edges per UAV: dist / det / cv", " / ".join(_f(s["edges"][k], 2) for k in ("distance", "detection", "common_view"))),
        ("layers", str(s["n_layers"])),
    ]
    if "distance_to_centralized" in s:
        d = s["distance_to_centralized"]
        rows.append(("distance to centralized: t (m) / R (deg)", f"{_f(d['rmse_t_m'], 4)} / {_f(d['rmse_r_deg'], 4)}"))
    for r in rows:
        t.add_row(*r)
    console.print(t)
    print_notes(coverage_notes(s))


def print_table(t: ReportTable) -> None:
    """One of the report's tables (its first column names the row and is never cut), then its notes."""
    kw = {"box": box.SIMPLE_HEAD, "show_edge": False, "padding": (0, 0, 0, 1)} if t.compact else {}
    rt = Table(title=t.title, **kw)
    for k, col in enumerate(t.columns):
        if k == 0:
            rt.add_column(col, justify="left", no_wrap=True, min_width=max((len(str(r[0])) for r in t.rows), default=0))
        else:
            rt.add_column(col, justify="right")
    for r in t.rows:
        rt.add_row(*[str(x) for x in r])
    console.print(rt)
    print_notes(t.notes)


def print_compare(results: dict[str, dict]) -> None:
    print_table(compare_table(results))
