"""uavrel paper: the paper's tables from the paper scenarios, the result cache, bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

import uavrel.paper.runs as paper_runs
from uavrel.cli import app
from uavrel.experiment import Config, Experiment
from uavrel.paper import PaperResult, run_paper, update_docs
from uavrel.paper.cache import ResultCache, source_hash
from uavrel.paper.runs import load_scenarios, local_graphs, plan
from uavrel.paper.tables import DASH, PAPER_ACCT, fmt_pm, table2
from uavrel.paper.values import TABLE2

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
ROWS = ("Centralized", "PBM Parallel", "PBM Sequential", "PBM RIPPLE", "DGS", "ASAPP")


def _paper(args: list[str]):
    return CliRunner().invoke(app, ["paper", *args])


@pytest.fixture(scope="module")
def table2_dir(tmp_path_factory) -> tuple[Path, str]:
    """CI's reduced Table II: paper-5, one seed, end to end through the CLI."""
    out = tmp_path_factory.mktemp("paper")
    r = _paper(["table2", "--sizes", "5", "--seeds", "1", "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    return out, r.output


def _row(md: str, name: str) -> list[str]:
    line = next(x for x in md.splitlines() if x.startswith(f"| 5 | {name} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_table2_has_every_row_and_the_papers_value_beside_ours(table2_dir) -> None:
    out, output = table2_dir
    md = (out / "table2.md").read_text()
    assert md in output                                    # what it printed is what it wrote
    header = next(x for x in md.splitlines() if x.startswith("| UAVs | method |"))
    cols = [c.strip() for c in header.strip("|").split("|")]
    assert {"paper tE (m)", "paper RE (deg)", "paper time (ms)", "iter time (ms)",
            "iter time, paper acct. (ms)", "determined / N"} <= set(cols)
    for name in ROWS:
        row = _row(md, name)
        key = {"PBM Parallel": "parallel", "PBM Sequential": "sequential", "PBM RIPPLE": "ripple"}.get(name, name.lower())
        p = TABLE2[5][key]
        assert row[cols.index("paper tE (m)")] == f"{p[0]:g}"
        assert row[cols.index("paper time (ms)")] == f"{p[2]:g}"
        float(row[cols.index("tE all (m)")])                # one seed: a number, no spread (DGS, ASAPP too)
    assert "RIPPLE/parallel" in md and "RIPPLE/sequential" in md
    assert "uavrel paper table2 --sizes 5 --seeds 1" in md
    assert "runs: 6 (0 from the cache" in output


def test_a_second_call_reads_every_run_from_the_cache(table2_dir, monkeypatch) -> None:
    out, _ = table2_dir
    n_files = len(list((out / "cache").glob("*.json")))
    assert n_files == 6

    class NoRuns(Experiment):
        def __init__(self, *a, **k):
            raise AssertionError("a cached run was run again")

    monkeypatch.setattr(paper_runs, "Experiment", NoRuns)
    first = (out / "table2.md").read_text()
    r = _paper(["table2", "--sizes", "5", "--seeds", "1", "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    assert "runs: 6 (6 from the cache" in r.output
    assert (out / "table2.md").read_text() == first
    assert len(list((out / "cache").glob("*.json"))) == n_files
    res = run_paper("table2", [5], [1], out=out)
    assert (res.runs, res.cached) == (6, 6)


def test_a_summary_without_the_paper_accounting_key_prints_a_dash(table2_dir) -> None:
    out, _ = table2_dir
    res = run_paper("table2", [5], [1], out=out)
    stripped = {k: {kk: vv for kk, vv in v.items() if kk != PAPER_ACCT} for k, v in res.results.items()}
    md = table2(stripped, [5], [1])
    header = [c.strip() for c in md.splitlines()[0].strip("|").split("|")]
    row = _row(md, "PBM RIPPLE")
    assert row[header.index("iter time, paper acct. (ms)")] == DASH
    assert row[header.index("iter time (ms)")] != DASH


def test_mean_std_formatting() -> None:
    assert fmt_pm([1.0, 2.0, 3.0], 2) == "2.00 ± 1.00"        # sample std
    assert fmt_pm([0.25], 3) == "0.250"                      # one seed: no spread
    assert fmt_pm([1.0, None, 3.0], 1) == "2.0 ± 1.4"         # missing values left out
    assert fmt_pm([None, float("nan")]) == DASH
    assert fmt_pm([]) == DASH


def test_the_cache_key_changes_with_an_override_the_seed_and_the_configuration() -> None:
    base = plan(load_scenarios(SCEN, [5], [1]), ("ripple-pbm", "parallel-pbm"))
    again = plan(load_scenarios(SCEN, [5], [1]), ("ripple-pbm", "parallel-pbm"))
    other = plan(load_scenarios(SCEN, [5], [1], ["sensors.uwb.sigma_m=0.2"]), ("ripple-pbm", "parallel-pbm"))
    seed2 = plan(load_scenarios(SCEN, [5], [2]), ("ripple-pbm", "parallel-pbm"))
    assert [s.key for s in base] == [s.key for s in again]
    assert base[0].key != base[1].key
    assert not {s.key for s in base} & {s.key for s in other}
    assert not {s.key for s in base} & {s.key for s in seed2}


def test_the_source_hash_follows_the_code_not_the_table_layout(tmp_path: Path) -> None:
    (tmp_path / "paper").mkdir()
    (tmp_path / "sim.py").write_text("a = 1\n")
    (tmp_path / "paper" / "tables.py").write_text("layout = 1\n")
    h0 = source_hash.__wrapped__(tmp_path)
    (tmp_path / "paper" / "tables.py").write_text("layout = 2\n")
    assert source_hash.__wrapped__(tmp_path) == h0
    (tmp_path / "sim.py").write_text("a = 2\n")
    assert source_hash.__wrapped__(tmp_path) != h0


def test_an_unreadable_cache_file_is_a_miss(tmp_path: Path) -> None:
    c = ResultCache(tmp_path)
    c.put("k", {}, {"x": 1})
    assert c.get("k") == {"x": 1}
    c.path("k").write_text("{cut")
    assert c.get("k") is None and (c.hits, c.misses) == (1, 1)


def test_table1_counts_the_edges_the_schemes_build() -> None:
    s = load_scenarios(SCEN, [5], [1])[5, 1]
    exp = Experiment(s)
    g = local_graphs(s, exp.suite, "pbm")
    _, summ = exp.run(Config("ripple", "pbm"))
    assert g["edges"] == pytest.approx(summ["edges"])
    assert g["build_ms_mean"] > 0 and g["n_graphs"] == s.n_uavs


def test_update_docs_replaces_its_own_section_only(tmp_path: Path) -> None:
    doc = tmp_path / "RESULTS.md"

    def res(name: str, text: str) -> PaperResult:
        return PaperResult(name, [5], [1], [], f"## {name}\n\n{text}\n", 0, 0)

    update_docs(res("table2", "first"), doc)
    update_docs(res("table1", "edges"), doc)
    update_docs(res("table2", "second"), doc)
    text = doc.read_text()
    assert "second" in text and "first" not in text and "edges" in text
    assert text.index("## table1") < text.index("## table2")      # the paper's order
    png = tmp_path / "out" / "fig9.png"
    png.parent.mkdir()
    png.write_bytes(b"\x89PNG")
    update_docs(PaperResult("fig9", [20], [1], [], "## fig9\n", 0, 0, figure=png), doc)
    assert (tmp_path / "fig9.png").read_bytes() == b"\x89PNG" and "![fig9](fig9.png)" in doc.read_text()


def test_several_values_after_one_option_are_parsed() -> None:
    r = _paper(["table2", "--seeds", "1", "2", "--sizes", "5", "7", "-q"])
    assert "--sizes 7: no scenario file" in str(r.exception)
    r = _paper(["table2", "--sizes", "5", "--seeds", "1", "x", "-q"])
    assert "--seeds 'x': not a whole number" in str(r.exception)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uavrel.cli", "paper", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("args, msg", [
    (["table9"], "unknown experiment 'table9'"),
    (["table2", "--sizes", "7"], "--sizes 7: no scenario file"),
    (["table2", "--seeds", "one"], "not a whole number"),
    (["table2", "--seeds", "-1"], "seeds are whole numbers >= 0"),
    (["table2", "--sizes", "5", "--set", "no.such=1"], "no"),
])
def test_bad_input_is_one_line_and_exit_2(args: list[str], msg: str) -> None:
    r = _cli(*args)
    assert r.returncode == 2, r.stderr
    assert msg in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
