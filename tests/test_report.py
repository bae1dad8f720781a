"""uavrel report: tables and plots of a run directory, and of a --compare directory."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from uavrel.cli import app
from uavrel.report import ReportError, make_report

SCEN = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cmp") / "run"
    r = CliRunner().invoke(app, ["sim", str(SCEN / "quickstart.yaml"), "--compare", "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    return out


def test_compare_directory_gets_the_side_by_side_table_and_one_convergence_plot(compare_dir: Path) -> None:
    results = json.loads((compare_dir / "compare.json").read_text())
    rep = make_report(compare_dir)
    (table,) = rep.tables
    assert [row[0] for row in table.rows] == list(results)
    ripple = next(row for row in table.rows if row[0] == "ripple-pbm")
    assert ripple[3] == results["ripple-pbm"]["rounds"]
    assert float(ripple[4]) == pytest.approx(results["ripple-pbm"]["iteration_virtual_time_ms"], abs=0.05)
    (plot,) = rep.plots
    assert plot == compare_dir / "report" / "convergence_compare.png"
    assert plot.stat().st_size > 10_000


def test_each_configuration_of_a_compare_is_a_run_directory_of_its_own(compare_dir: Path) -> None:
    run = compare_dir / "parallel-nbm"
    rep = make_report(run, plots=True)
    titles = [t.title for t in rep.tables]
    assert titles[0] == "run" and any(t.startswith("convergence") for t in titles)
    summary = json.loads((run / "summary.json").read_text())
    packets = next(t for t in rep.tables if t.title.startswith("radio packets"))
    total = packets.rows[-1]
    assert total[1] == summary["packets"]["init_total"] and total[2] == summary["packets"]["iteration_total"]
    assert {p.name for p in rep.plots} == {"convergence.png", "packets_per_uav.png", "topology.png", "latency.png"}


def _report_cli(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uavrel.cli", "report", str(path)],
                          capture_output=True, text=True, timeout=120)


def test_a_bad_directory_is_one_line_and_exit_2(tmp_path: Path) -> None:
    r = _report_cli(tmp_path / "nowhere")
    assert r.returncode == 2 and "no such run directory" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "compare.json").write_text("{not json")
    r = _report_cli(bad)
    assert r.returncode == 2 and "unreadable compare.json" in r.stderr and "Traceback" not in r.stderr
    (bad / "compare.json").write_text(json.dumps({"ripple-pbm": {"scheme": "ripple"}}))
    with pytest.raises(ReportError, match="lacks a field"):
        make_report(bad)
