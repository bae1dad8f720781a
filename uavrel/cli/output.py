"""Terminal output of the CLI: progress display, results tables (rich) and the same tables as
markdown, CSV or JSON for files.

A table wider than the terminal is split into parts by columns, each part repeating the first
(naming) column, so that no figure is cut: rich shortens a cell that does not fit with "…".
The width is ``COLUMNS`` when set, else the terminal's, else (output to a pipe or file)
:data:`PIPE_WIDTH`.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from rich import box
from rich.console import Console
from rich.measure import Measurement
from rich.padding import Padding
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table
from rich.text import Text

from uavrel.report import Table as ReportTable, compare_table, run_table

#: Output formats of the results tables: ``table`` for a person, the others for files.
FORMATS = ("table", "md", "csv", "json")
#: Console width when stdout is neither a terminal nor given a width by ``COLUMNS``: wide enough
#: that a pipe into grep or a file gets each table whole.
PIPE_WIDTH = 200


def console() -> Console:
    """A console for stdout, sized when it is used (so ``COLUMNS`` set by a caller counts)."""
    cols = os.environ.get("COLUMNS", "")
    if cols.isdigit() and int(cols) > 0:
        return Console(width=int(cols))
    probe = Console()
    return probe if probe.is_terminal else Console(width=PIPE_WIDTH)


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


def print_notes(lines: list[str], con: Console | None = None) -> None:
    """Lines under a table; a wrapped line keeps its indent."""
    con = con or console()
    for line in lines:
        body = line.lstrip(" ")
        con.print(Padding(Text(body), (0, 0, 0, len(line) - len(body)), expand=False), highlight=False)


def _rich_table(t: ReportTable, cols: list[int], title: str | None, wrap_first: bool = False) -> Table:
    """``wrap_first``: the naming column may wrap (a two-column table wider than the console,
    where splitting cannot help: better a wrapped name than a cut figure)."""
    kw = {"box": box.SIMPLE_HEAD, "show_edge": False, "padding": (0, 0, 0, 1)} if t.compact else {}
    rt = Table(title=title, **kw)
    for k in cols:
        if k == 0:
            rt.add_column(t.columns[0], justify="left", no_wrap=not wrap_first,
                          min_width=None if wrap_first else max((len(str(r[0])) for r in t.rows), default=0))
        else:
            rt.add_column(t.columns[k], justify="right", no_wrap=True)
    for r in t.rows:
        rt.add_row(*[str(r[k]) for k in cols])
    return rt


def _width(con: Console, rt: Table) -> int:
    """The table's natural width (``Console.measure`` caps it at the console's width)."""
    return Measurement.get(con, con.options.update(max_width=10_000), rt).maximum


def column_groups(t: ReportTable, con: Console) -> list[list[int]]:
    """The table's columns in parts that each fit the console, each part led by column 0."""
    groups: list[list[int]] = [[0]]
    for k in range(1, len(t.columns)):
        trial = groups[-1] + [k]
        if len(trial) > 2 and _width(con, _rich_table(t, trial, None)) > con.width:
            groups.append([0, k])
        else:
            groups[-1] = trial
    return groups


def print_table(t: ReportTable, con: Console | None = None) -> None:
    """One of the report's tables (its first column names the row and is never cut), in as many
    parts as the width needs, then its notes."""
    con = con or console()
    groups = column_groups(t, con)
    for i, cols in enumerate(groups):
        title = t.title if i == 0 else None
        if len(groups) > 1:
            title = f"{t.title} (part 1 of {len(groups)})" if i == 0 else f"(part {i + 1} of {len(groups)})"
        rt = _rich_table(t, cols, title)
        if len(cols) == 2 and _width(con, rt) > con.width:
            rt = _rich_table(t, cols, title, wrap_first=True)
        con.print(rt)
    print_notes(t.notes, con)


def _flat(col: str) -> str:
    return " ".join(col.split())


def to_markdown(tables: list[ReportTable]) -> str:
    out: list[str] = []
    for t in tables:
        out += [f"### {t.title}", "", "| " + " | ".join(_flat(c) for c in t.columns) + " |",
                "|" + "|".join("---" if k == 0 else "---:" for k in range(len(t.columns))) + "|"]
        out += ["| " + " | ".join(str(x).replace("|", "\\|") for x in r) + " |" for r in t.rows]
        if t.notes:
            out += [""] + [f"- {n.strip()}" for n in t.notes]
        out.append("")
    return "\n".join(out)


def to_csv(tables: list[ReportTable]) -> str:
    """One block per table: ``# title``, the header, the rows, ``# note`` lines; a blank line
    between blocks (``pandas.read_csv(..., comment="#")`` reads a block)."""
    buf = io.StringIO()
    for k, t in enumerate(tables):
        if k:
            buf.write("\n")
        buf.write(f"# {t.title}\n")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([_flat(c) for c in t.columns])
        w.writerows(t.rows)
        for n in t.notes:
            buf.write(f"# {n.strip()}\n")
    return buf.getvalue()


def to_json(tables: list[ReportTable]) -> str:
    return json.dumps([{"title": t.title, "columns": [_flat(c) for c in t.columns], "rows": t.rows,
                        "notes": [n.strip() for n in t.notes]} for t in tables], indent=1)


def print_tables(tables: list[ReportTable], fmt: str = "table") -> None:
    """The tables in the format asked for (``table``: rich, split to the terminal's width)."""
    if fmt == "table":
        con = console()
        for t in tables:
            print_table(t, con)
        return
    text = {"md": to_markdown, "csv": to_csv, "json": to_json}[fmt](tables)
    print(text, end="" if text.endswith("\n") else "\n")


def run_events(run_dir: Path | None) -> Iterator[dict] | None:
    """The reception records of a run directory's traces (for the latencies, the only records the
    run table reads), decoded one at a time as the table reads them; None without one. A long
    run's traces hold millions of records (34 M for DGS at 100 UAVs, 3.7 GB): decoded into one
    list they exhausted the machine's memory after the run had written its summary."""
    if run_dir is None:
        return None
    from uavrel.report import RunEvents

    return iter(RunEvents(Path(run_dir), frozenset({"recv"})))


def print_summary(s: dict, run_dir: Path | None = None, fmt: str = "table") -> None:
    """A run's figures (:func:`uavrel.report.run_table`): the error over all UAVs first; with
    ``run_dir``, the message latencies from its trace; under the table, the UAVs the measurements
    do not determine and why."""
    print_tables([run_table(s, run_events(run_dir))], fmt)


def print_compare(results: dict[str, dict], fmt: str = "table") -> None:
    print_tables([compare_table(results)], fmt)
