"""uavrel paper jsac18-*: the 2018 paper's tables in a reduced form (CI), the cache, the docs, bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

import uavrel.paper.jsac18_runs as runs18
from uavrel.cli import app
from uavrel.paper import EXPERIMENTS, PaperError, run_paper
from uavrel.paper.jsac18 import Jsac18Options, improvement, run

REDUCED = ["--runs", "2", "--slots", "5", "--uavs", "8", "--settings", "55:1,45:5", "-q", "--workers", "1"]


def _paper(args: list[str]):
    return CliRunner().invoke(app, ["paper", *args])


@pytest.fixture(scope="module")
def table3_dir(tmp_path_factory) -> tuple[Path, str]:
    """CI's reduced Table III: 8 UAVs, 5 slots, 2 runs per setting, through the CLI."""
    out = tmp_path_factory.mktemp("jsac18")
    r = _paper(["jsac18-table3", *REDUCED, "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out, r.output


def test_table3_shows_published_and_refined_methods_the_papers_values_and_the_options(table3_dir) -> None:
    out, output = table3_dir
    md = (out / "jsac18-table3.md").read_text()
    assert md in output
    assert "**controls: off**" in md and "expanding swarm" in md and "dt = 0.25 s" in md
    pub = next(x for x in md.splitlines() if x.startswith("| setting | runs | WCKF | ARAP | EKF | SDP |"))
    assert "paper % printed" in pub and "paper % from its errors" in pub
    assert "| setting | WCKF+refined | ARAP+SMACOF | EKF+SMACOF | SDP+SMACOF |" in md
    row = next(x for x in md.splitlines() if x.startswith("| R = 55 m, σ = 1 m | 2 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert "±" in cells[2]                                   # two runs: mean ± std
    assert cells[-3:] == ["0.98 / 1.32 / 1.25 / 1.35", "21.6 %", "21.6 %"]
    assert "32.5 %" in md and "37.6 %" in md                 # the paper's inconsistency, stated
    assert "trials: 4 (0 from the cache" in output


def test_table4_and_fig10_reuse_the_tracking_runs(table3_dir, monkeypatch) -> None:
    out, _ = table3_dir
    monkeypatch.setattr(runs18, "run_trial", lambda t: (_ for _ in ()).throw(AssertionError("recomputed")))
    for name in ("jsac18-table4", "jsac18-fig10"):
        r = _paper([name, *REDUCED, "--out", str(out)])
        assert r.exit_code == 0, r.output
        assert "trials: 4 (4 from the cache" in r.output
    assert (out / "jsac18-fig10.png").stat().st_size > 10_000
    md4 = (out / "jsac18-table4.md").read_text()
    assert "slots 50-100" in md4 and "28.2 %" in md4          # the paper's Table IV beside ours


def test_controls_are_another_input(table3_dir) -> None:
    out, _ = table3_dir
    res = run("jsac18-table3", Jsac18Options(runs=1, slots=5, uavs=8, settings=((55, 1),), controls=True), out)
    assert (res.runs, res.cached) == (1, 0)
    assert "**controls: on**" in res.markdown and "--controls" in res.command


def test_fig7_reduced_and_the_results_document(tmp_path) -> None:
    r = _paper(["jsac18-fig7", "--runs", "1", "--radii", "40,60", "--sigmas", "1", "--nodes", "14", "-q",
                "--workers", "1", "--out", str(tmp_path), "--write-docs", "--docs-file", str(tmp_path / "R.md")])
    assert r.exit_code == 0, r.output
    md = (tmp_path / "jsac18-fig7.md").read_text()
    assert "| R (m) | σ (m) | topologies | mean degree | WCS | ARAP | SDP | EKF | WCS+SMACOF |" in md
    assert "WCS below ARAP, SDP and EKF (as published) in" in md
    doc = (tmp_path / "R.md").read_text()
    assert "<!-- uavrel paper jsac18-fig7: begin -->" in doc and "![jsac18-fig7](jsac18-fig7.png)" in doc
    assert (tmp_path / "jsac18-fig7.png").exists()


def test_names_cannot_clash_with_the_2023_experiments_and_run_paper_refuses_them() -> None:
    names18 = [e for e in EXPERIMENTS if e.startswith("jsac18-")]
    assert names18 == ["jsac18-fig7", "jsac18-table3", "jsac18-table4", "jsac18-fig10"]
    with pytest.raises(PaperError, match="jsac18"):
        run_paper("jsac18-table3")
    r = _paper(["--help"])
    assert "jsac18-<its table or figure number>" in " ".join(r.output.split())


@pytest.mark.parametrize("args, msg", [
    (["jsac18-table3", "--runs", "0"], "--runs must be at least 1"),
    (["jsac18-table3", "--regime", "/nonexistent/r.yaml"], "cannot read"),
    (["jsac18-fig7", "--radii", "40,x"], "--radii"),
])
def test_bad_input_is_one_line_exit_2(args: list[str], msg: str, tmp_path) -> None:
    r = subprocess.run([sys.executable, "-m", "uavrel.cli", "paper", *args, "--out", str(tmp_path), "-q"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert msg in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_the_code_hash_ignores_docstrings(tmp_path, monkeypatch) -> None:
    pkg = tmp_path / "uavrel"
    (pkg / "formation").mkdir(parents=True)
    src = (Path(runs18.__file__).parents[1] / "formation" / "mds.py").read_text()
    (pkg / "formation" / "mds.py").write_text(src)
    monkeypatch.setattr(runs18, "PACKAGE_DIR", pkg)
    runs18.code_hash.cache_clear()
    h1 = runs18.code_hash()
    (pkg / "formation" / "mds.py").write_text(src.replace('"""', '"""Edited. ', 1) + "\n# a comment\n")
    runs18.code_hash.cache_clear()
    assert runs18.code_hash() == h1
    (pkg / "formation" / "mds.py").write_text(src + "\nX = 1\n")
    runs18.code_hash.cache_clear()
    assert runs18.code_hash() != h1
    runs18.code_hash.cache_clear()


def test_improvement_is_the_papers_formula() -> None:
    assert improvement(1.79, 2.87) == pytest.approx(37.63, abs=0.01)


def test_cached_only_tabulates_what_is_there_and_says_so(table3_dir, monkeypatch) -> None:
    out, _ = table3_dir
    monkeypatch.setattr(runs18, "run_trial", lambda t: (_ for _ in ()).throw(AssertionError("ran")))
    res = run("jsac18-table3", Jsac18Options(runs=3, slots=5, uavs=8, settings=((55, 1), (45, 5)),
                                             cached_only=True), out)
    assert res.runs == 4
    assert "**Partial: 4 of the command's 6 trials**" in res.markdown


def test_fig7_summary_counts_every_radius_and_names_who_wins_instead():
    """At R = 40 and 50 m the summary says where WCS is lowest (the paper's CDF settings); over
    every radius run it also counts them and names the method lowest where WCS is not."""
    from uavrel.formation.bench import StaticSettings
    from uavrel.paper.jsac18 import fig7
    from uavrel.paper.jsac18_runs import Trial

    s = StaticSettings()
    methods = list(s.methods)

    def rec(wcs: float, arap: float) -> dict:
        errs = {m: [50.0] for m in methods}
        errs["wcs"], errs["arap"] = [wcs], [arap]
        return {"errors": errs, "mean_degree": 4.0, "sdp_status": "optimal"}

    results = {Trial("static", 40.0, 1.0, 0, s): rec(10.0, 20.0),
               Trial("static", 50.0, 1.0, 0, s): rec(10.0, 20.0),
               Trial("static", 60.0, 1.0, 0, s): rec(30.0, 20.0)}
    text = fig7(results, s, None)
    assert "in 2 of 2 settings at R = 40 and 50 m; over every radius run, in 2 of 3 (lowest instead: ARAP in 1)" in text
