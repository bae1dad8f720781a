"""uavrel paper table3 / fig13 / fig14 (uavrel/paper/sweeps.py, sweep_tables.py) on a reduced form: paper-5,
one seed, the synthetic front end -- every row, the paper's values beside ours, the ordering
verdicts, the PNG, the cache and the results document."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

import uavrel.paper.sweeps as sweeps
from uavrel.cli import app
from uavrel.experiment import Experiment
from uavrel.paper import run_paper, update_docs
from uavrel.paper.sweeps import TABLE3_ROWS, fig14_ks, fig14_rows
from uavrel.paper.values import TABLE3, TABLE3_LABELS

REPO = Path(__file__).resolve().parent.parent
CHEAP = ["--sizes", "5", "--seeds", "1", "--set", "sensors.common_view.front_end=synthetic", "-q"]


def _paper(args: list[str]):
    return CliRunner().invoke(app, ["paper", *args])


@pytest.fixture(scope="module")
def table3_dir(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("table3")
    r = _paper(["table3", *CHEAP, "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out, r.output


def _cells(md: str, prefix: str) -> list[str]:
    line = next(x for x in md.splitlines() if x.startswith(prefix))
    return [c.strip() for c in line.strip("|").split("|")]


def test_table3_rows_carry_the_papers_values_and_both_readings(table3_dir) -> None:
    out, output = table3_dir
    md = (out / "table3.md").read_text()
    assert md in output and (out / "table3.png").stat().st_size > 0
    for key, label in TABLE3_LABELS.items():
        row = _cells(md, f"| 5 | {label} |")
        assert row[2:4] == [f"{TABLE3[key][0]:g}", f"{TABLE3[key][1]:g}"]
        float(row[4].split(" (")[0]), float(row[7])      # ours: sensor off and edges absent, one seed
    # without UWB nothing has a scale: LTI places UAV 1 alone, and the verdict counts that row worse
    no_uwb = _cells(md, "| 5 | Without UWB |")
    assert no_uwb[6] == "1.0 / 1.0 / 5" and no_uwb[4].endswith("(over the 1 placed)")
    assert md.count("the paper's ordering (every row worse in both)") == 2
    assert "runs: 14 (0 from the cache" in output


def test_table3_second_call_reads_every_run_from_the_cache(table3_dir, monkeypatch, tmp_path) -> None:
    out, _ = table3_dir

    class NoRuns(Experiment):
        def __init__(self, *a, **k):
            raise AssertionError("a cached run was run again")

    monkeypatch.setattr(sweeps, "Experiment", NoRuns)
    first = (out / "table3.md").read_text()
    res = run_paper("table3", [5], [1], ["sensors.common_view.front_end=synthetic"], out=out)
    assert (res.runs, res.cached) == (2 * len(TABLE3_ROWS), 2 * len(TABLE3_ROWS))
    assert res.markdown == first
    doc = update_docs(res, tmp_path / "RESULTS.md")
    text = doc.read_text()
    assert "<!-- uavrel paper table3: begin -->" in text and "![table3](table3.png)" in text
    assert (tmp_path / "table3.png").exists()


def test_fig14_runs_every_k_in_both_readings_and_judges_the_claim(tmp_path) -> None:
    assert fig14_ks(5) == [0, 1, 2, 4] and fig14_ks(20)[-1] == 19
    assert list(fig14_rows(5)) == ["gnss0", "gnss1", "gnss2", "gnss4", "gnss1+prior", "gnss2+prior", "gnss4+prior"]
    r = _paper(["fig14", *CHEAP, "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    md = (tmp_path / "fig14.md").read_text()
    for k in (0, 1, 2, 4):
        row = _cells(md, f"| 5 | {k} |")
        float(row[3]), float(row[8])                      # tE with the fixes as initial values, and as priors
    assert md.count("the paper's claim") == 2 and "plot without values" in md
    assert (tmp_path / "fig14.png").stat().st_size > 0
    assert "runs: 14 (0 from the cache" in r.output


def test_fig13_runs_both_models_over_the_periods_and_judges_the_claims(tmp_path, monkeypatch) -> None:
    from uavrel.paper.sweeps import FIG13_MOTION, load_row_scenarios

    # the experiment's motion comes first, so the user's --set reduces it
    s = load_row_scenarios("fig13", REPO / "scenarios", [5], [1], ["motion.periods=3"])[5, 1, "brownian"]
    assert "motion.periods=20" in FIG13_MOTION and s.motion.periods == 3
    assert (s.motion.model, s.motion.sigma_m, s.motion.period_s) == ("brownian", 5.0, 1.0)
    r = _paper(["fig13", *CHEAP, "--set", "motion.periods=3", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    md = (tmp_path / "fig13.md").read_text()
    dists = []
    for p in range(3):
        row = _cells(md, f"| 5 | {p} |")
        assert row[2] == str(p)                            # t (s): one period is 1 s
        dists.append(float(row[3]))
        assert all(float(c) >= 0 for c in row[4:10])      # edges per UAV by type, NBM then PBM
        assert float(row[6 + 3]) >= float(row[6])          # PBM has at least NBM's common views
        float(row[10]), float(row[13]), float(row[16])    # NBM, PBM and centralized tE
    assert len(set(dists)) == 3                            # the UAVs moved
    assert not any(x.startswith("| 5 | 3 |") for x in md.splitlines())
    assert md.count("): the error ") == 4 and md.count("tolerates sparsity better") == 2
    assert "our choice, not the paper's" in md and "plot without values" in md
    assert (tmp_path / "fig13.png").stat().st_size > 0
    assert "runs: 2 (0 from the cache" in r.output

    class NoRuns(Experiment):
        def __init__(self, *a, **k):
            raise AssertionError("a cached run was run again")

    monkeypatch.setattr(sweeps, "Experiment", NoRuns)
    res = run_paper("fig13", [5], [1], ["sensors.common_view.front_end=synthetic", "motion.periods=3"], out=tmp_path)
    assert (res.runs, res.cached) == (2, 2) and res.markdown == md
    text = update_docs(res, tmp_path / "docs" / "RESULTS.md").read_text()
    assert "<!-- uavrel paper fig13: begin -->" in text and (tmp_path / "docs" / "fig13.png").exists()


@pytest.mark.parametrize("args, msg", [
    (["fig14", "--sizes", "7"], "--sizes 7: no scenario file"),
    (["table3", "--set", "sensors.gnss.n_uavs=nine"], "sensors.gnss.n_uavs"),
])
def test_bad_sweep_input_is_one_line_and_exit_2(args: list[str], msg: str) -> None:
    r = subprocess.run([sys.executable, "-m", "uavrel.cli", "paper", *args, "-q", "--sizes", "5"] if "--sizes" not in args
                       else [sys.executable, "-m", "uavrel.cli", "paper", *args, "-q"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert msg in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
