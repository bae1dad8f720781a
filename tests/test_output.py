"""The results a person reads (uavrel/cli/output.py, report.run_table): what was estimated, in
words, every figure uncut at 80 columns, no two rows repeating, the full tables for files, and
--help without value types on flags (issue 18's "Output and help")."""

from __future__ import annotations

import csv
from array import array
import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from table_helpers import assert_uncut
from uavrel.cli import app
from uavrel.report import _events, latencies, run_table

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = ROOT / "scenarios" / "quickstart.yaml"
GLOSSARY = ROOT / "docs" / "GLOSSARY.md"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> tuple[Path, str]:
    """``COLUMNS=80 uavrel sim scenarios/quickstart.yaml``, a real process (seconds)."""
    out = tmp_path_factory.mktemp("q") / "run"
    env = {**os.environ, "COLUMNS": "80"}
    r = subprocess.run([sys.executable, "-m", "uavrel.cli", "sim", str(QUICKSTART), "-q", "--out", str(out)],
                       capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return out, r.stdout


def _summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


def test_the_run_table_fits_80_columns_with_every_figure_uncut(quick_run) -> None:
    run, text = quick_run
    assert_uncut(text.split("run directory:")[0], run_table(_summary(run), _events(run)), 80)


def test_the_table_says_what_was_estimated_and_where_its_terms_are_explained(quick_run) -> None:
    _, text = quick_run
    head = " ".join(text.split())
    assert "each UAV's 6-DOF pose (position and attitude) in UAV 1's body frame" in head
    assert "docs/GLOSSARY.md" in text
    # the paper terms the table keeps are each explained in the glossary
    glossary = GLOSSARY.read_text()
    for term in ("LTI", "determined", "layer", "NBM", "PBM", "eq. 15", "geodesic", "Virtual time",
                 "modelled", "Paper time model (V-C)", "Init_cmd", "RIPPLE"):
        assert term in glossary, term
    # ... and the jargon of the old table is gone from it
    for jargon in ("NBM/PBM edges", "dist / det / cv", "determined / initialised / all", "t / R)"):
        assert jargon not in text, jargon


def test_no_two_rows_repeat_the_same_numbers(quick_run) -> None:
    run, _ = quick_run
    s = _summary(run)
    assert s["n_determined"] == s["n_uavs"] == s["rmse_well_determined"]["n"]   # the case that repeated
    values = [r[1] for r in run_table(s, _events(run)).rows]
    assert len(values) == len(set(values)), values


def test_drops_are_words_not_a_python_dict(quick_run) -> None:
    run, text = quick_run
    s = _summary(run)
    assert s["drops"] == {"out_of_range": s["drops"]["out_of_range"]} and s["drops"]["out_of_range"] > 0
    assert "{" not in text and "out_of_range" not in text
    assert re.search(rf"dropped: heard from beyond radio range +│ +{s['drops']['out_of_range']} │", text), text


def test_a_sim_run_prints_its_message_latency_from_the_trace(quick_run) -> None:
    run, text = quick_run
    lat = latencies(_events(run))
    # packed doubles, not lists of float objects (a large run receives millions of messages)
    assert all(isinstance(v, array) and v.typecode == "d" for v in lat.values())
    it = np.asarray(lat[("virtual", "iteration")])
    init = np.asarray(lat[("virtual", "init")])
    assert len(it) and len(init)
    row = next(line for line in text.splitlines() if "message latency, init: p50 / p95" in line)
    p50, p95 = (float(x) for x in re.findall(r"([\d.]+)", row.split("│")[2])[:2])
    assert p50 == pytest.approx(np.percentile(init, 50), rel=0.01) and p95 == pytest.approx(np.percentile(init, 95), rel=0.01)
    assert "message latency, iterations: p50 / p95" in text
    assert "wall-clock latency" not in text        # an in-process run has none (its trace holds zeros)


def test_the_printed_latencies_read_the_trace_one_reception_at_a_time(quick_run) -> None:
    """print_summary's latencies come from the run directory's reception records, read lazily
    (a long run's traces do not fit in memory decoded) and equal to every record's."""
    from uavrel.cli.output import run_events

    run, _ = quick_run
    evs = run_events(run)
    assert not isinstance(evs, (list, tuple)) and iter(evs) is evs
    got = list(evs)
    assert got and {e["ev"] for e in got} == {"recv"}
    assert latencies(got) == latencies(_events(run))
    assert run_events(None) is None


def test_summary_numbers_are_the_summarys(quick_run) -> None:
    run, text = quick_run
    s = _summary(run)
    a = s["rmse_all"]
    assert f"{a['rmse_t_m']:.3f} m / {a['rmse_r_deg']:.3f}°" in text
    assert f"{s['lti_virtual_time_ms']:.1f} + {s['iteration_virtual_time_ms']:.1f} ms" in text
    assert f"{s['virtual_time_ms']:.1f} ms" in text


@pytest.mark.parametrize("fmt", ["md", "csv", "json"])
def test_format_gives_the_full_table_for_a_file(quick_run, fmt) -> None:
    run, _ = quick_run
    r = CliRunner().invoke(app, ["report", str(run), "--no-plots", "--format", fmt], env={"COLUMNS": "40"})
    assert r.exit_code == 0, r.output
    out = r.stdout
    s = _summary(run)
    head = run_table(s, _events(run))
    assert "…" not in out and "plot:" not in out
    if fmt == "json":
        tables = json.loads(out)
        assert tables[0]["rows"] == head.rows and tables[0]["columns"] == head.columns
        assert [t["title"] for t in tables][1].startswith("radio packets")
    elif fmt == "csv":
        block = out.split("\n\n")[0]
        rows = list(csv.reader(io.StringIO("\n".join(x for x in block.splitlines() if not x.startswith("#")))))
        assert rows[0] == head.columns and rows[1:] == [[str(c) for c in r] for r in head.rows]
    else:
        for row in head.rows:
            assert "| " + " | ".join(str(c) for c in row) + " |" in out


def test_sim_format_json_keeps_stdout_for_the_table(tmp_path) -> None:
    synth = ROOT / "scenarios" / "synthetic-quickstart.yaml"
    r = CliRunner().invoke(app, ["sim", str(synth), "-q", "--set", "n_uavs=6", "--out", str(tmp_path / "r"),
                                 "--format", "json"])
    assert r.exit_code == 0, r.output
    (table,) = json.loads(r.stdout)
    assert table["rows"][0][0].startswith("error over all 6 UAVs")
    assert "run directory:" in r.stderr


def test_an_unknown_format_is_one_line_and_nothing_is_run(tmp_path) -> None:
    r = subprocess.run([sys.executable, "-m", "uavrel.cli", "sim", str(QUICKSTART), "-q", "--format", "xml",
                        "--out", str(tmp_path / "r")], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 2 and r.stderr.strip() == "error: --format xml: expected one of table, md, csv, json"
    assert not (tmp_path / "r").exists()


HELPS = [[], ["sim"], ["swarm", "up"], ["swarm", "router"], ["agent"], ["report"], ["scenario", "validate"],
         ["scenario", "show"], ["pgo"], ["paper", "table2"], ["paper", "table3"], ["paper", "jsac18-table3"],
         ["vision", "relpose"], ["formation"], ["formation", "bench", "static"], ["formation", "bench", "tracking"],
         ["formation", "bench", "runtime"]]


@pytest.mark.parametrize("cmd", HELPS, ids=lambda c: " ".join(c) or "root")
def test_help_shows_no_value_type_on_flags_or_lists(cmd) -> None:
    r = CliRunner().invoke(app, [*cmd, "--help"], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    assert "<bool>" not in r.output and "<list" not in r.output, r.output


@pytest.mark.parametrize("cmd", [["sim"], ["swarm", "up"]], ids=" ".join)
def test_help_shows_where_scheme_and_model_default_from(cmd) -> None:
    r = CliRunner().invoke(app, [*cmd, "--help"], env={"COLUMNS": "200"})
    text = " ".join(r.output.replace("│", " ").split())
    assert "[default: (the scenario's estimation.scheme, ripple if it sets none)]" in text, text
    assert "[default: (the scenario's estimation.model, pbm if it sets none)]" in text, text


def test_the_root_help_links_the_glossary() -> None:
    r = subprocess.run([sys.executable, "-m", "uavrel.cli", "--help"], capture_output=True, text=True,
                       timeout=120, cwd=ROOT, env={**os.environ, "COLUMNS": "100"})
    assert r.returncode == 0 and "docs/GLOSSARY.md" in r.stdout
    assert "docs/GLOSSARY.md" in (ROOT / "README.md").read_text()
