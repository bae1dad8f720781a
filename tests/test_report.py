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
    # the first figures: the error over all UAVs; the determined and well-determined ones are the
    # same UAVs on quickstart (every one determined), so their columns would repeat it and are left out
    n = results["ripple-pbm"]["n_uavs"]
    assert all(s["rmse_determined"]["n"] == s["rmse_well_determined"]["n"] == n for s in results.values())
    assert table.columns[1].startswith(f"all {n} UAVs") and table.columns[2] == "rounds"
    assert not any(c.startswith(("determined", "well-det.")) for c in table.columns)
    col = {c: k for k, c in enumerate(table.columns)}
    ripple = next(row for row in table.rows if row[0] == "ripple-pbm")
    a = results["ripple-pbm"]["rmse_all"]
    assert [float(x) for x in ripple[1].split("/")] == pytest.approx([a["rmse_t_m"], a["rmse_r_deg"]], rel=0.01)
    assert ripple[col["rounds"]] == results["ripple-pbm"]["rounds"]
    assert float(ripple[col["iter\nvirt ms"]]) == pytest.approx(results["ripple-pbm"]["iteration_virtual_time_ms"], abs=0.05)
    # the communication cost of the whole run beside the iteration figures: init bytes, air time, LTI time
    r = results["ripple-pbm"]
    assert float(ripple[col["init\nB/UAV"]]) == pytest.approx(r["bytes"]["init_per_uav_mean"], abs=0.5)
    assert float(ripple[col["init air\nms/UAV"]]) == pytest.approx(
        r["bytes"]["init_per_uav_mean"] * 8e3 / r["radio"]["bitrate_bps"], abs=0.05)
    assert float(ripple[col["LTI\nvirt ms"]]) == pytest.approx(r["lti_virtual_time_ms"], abs=0.05)
    (plot,) = rep.plots
    assert plot == compare_dir / "report" / "convergence_compare.png"
    assert plot.stat().st_size > 10_000


def test_each_configuration_of_a_compare_is_a_run_directory_of_its_own(compare_dir: Path) -> None:
    run = compare_dir / "parallel-nbm"
    rep = make_report(run, plots=True)
    titles = [t.title for t in rep.tables]
    assert titles[0].startswith("sim run, parallel-nbm, ") and any(t.startswith("convergence") for t in titles)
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


@pytest.fixture(scope="module")
def undetermined_run(tmp_path_factory) -> tuple[Path, str]:
    """quickstart without common views, centralized: some UAVs are not determined (seconds)."""
    out = tmp_path_factory.mktemp("und") / "run"
    r = CliRunner().invoke(app, ["sim", str(SCEN / "quickstart.yaml"), "--scheme", "centralized",
                                 "--set", "sensors.common_view.enabled=false", "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    return out, r.output


def _headline_order(text: str, s: dict) -> list[int]:
    """Where the all-UAV, determined and (when fewer) well-determined rows are in ``text``."""
    keys = [f"error over all {s['n_uavs']} UAVs", f"error over the {s['n_determined']} determined UAVs"]
    if s["rmse_well_determined"]["n"] != s["n_determined"]:
        keys.append(f"error over the {s['rmse_well_determined']['n']} well-determined UAVs")
    return [text.index(k) for k in keys]


def test_the_error_over_all_uavs_comes_first_and_each_undetermined_uav_is_named(undetermined_run) -> None:
    out, text = undetermined_run
    s = json.loads((out / "summary.json").read_text())
    n = s["n_uavs"]
    assert s["n_determined"] < n
    for key in ("rmse_all", "rmse_determined", "rmse_well_determined", "n_determined"):
        assert key in s
    # the all-UAV line is the table's first row, then the determined ones (n), the well-determined (n)
    first_row = next(line for line in text.splitlines() if "│" in line and "figure" not in line)
    assert f"error over all {n} UAVs" in first_row and f"{s['rmse_all']['rmse_t_m']:.3f} m" in first_row
    order = _headline_order(text, s)
    assert order == sorted(order) and order[-1] < text.index("converged")
    # a warning and one line per undetermined UAV under the table
    und = s["undetermined"]
    assert len(und) == n - s["n_determined"]
    assert {"uav", "reason", "pos_std_m", "rot_std_deg", "n_ranges", "n_detections", "n_common_views"} <= set(und[0])
    assert f"error over all {n} UAVs includes them" in text
    warning = text.index("warning: ")
    for u in und:
        assert u["reason"].startswith(f"UAV {u['uav']}: ") and "not pinned" in u["reason"]
        assert u["n_common_views"] == 0
        assert text.index(f"UAV {u['uav']}: ") > warning


def test_report_prints_the_same_headline_and_undetermined_lines(undetermined_run) -> None:
    out, _ = undetermined_run
    r = CliRunner().invoke(app, ["report", str(out), "--no-plots"])
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    order = _headline_order(r.output, s)
    assert order == sorted(order) and order[-1] < r.output.index("radio packets")
    for u in s["undetermined"]:
        assert f"UAV {u['uav']}: " in r.output


@pytest.mark.parametrize("width", [100, 80])
def test_the_compare_table_prints_every_figure_uncut(compare_dir: Path, width: int) -> None:
    """``uavrel report`` on a compare directory (the table ``sim --compare`` prints) at 100 and 80
    columns: in parts that fit, each figure whole on its row's line."""
    from table_helpers import assert_uncut
    from uavrel.report import compare_table

    r = CliRunner().invoke(app, ["report", str(compare_dir), "--no-plots"], env={"COLUMNS": str(width)})
    assert r.exit_code == 0, r.output
    results = json.loads((compare_dir / "compare.json").read_text())
    assert_uncut(r.stdout, compare_table(results), width)
    assert "(part 1 of " in r.stdout


def test_sim_compare_prints_its_table_uncut_at_100_columns(tmp_path: Path) -> None:
    from table_helpers import assert_uncut
    from uavrel.report import compare_table

    synth = SCEN / "synthetic-quickstart.yaml"
    r = CliRunner().invoke(app, ["sim", str(synth), "--compare", "--only", "centralized,sequential,ripple", "-q",
                                 "--out", str(tmp_path / "r")], env={"COLUMNS": "100"})
    assert r.exit_code == 0, r.output
    results = json.loads((tmp_path / "r" / "compare.json").read_text())
    assert_uncut(r.stdout.split("run directory:")[0], compare_table(results), 100)


def test_an_online_run_gets_its_periods_plotted(tmp_path):
    """summary.json's periods -> report/periods.png (uavrel/plots.py), beside the usual plots."""
    from uavrel.experiment import Config, Experiment
    from uavrel.report import make_report
    from uavrel.scenario import load_scenario

    run = tmp_path / "run"
    s = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "synthetic-quickstart.yaml",
                      ["n_uavs=6", "motion.periods=2", "estimation.max_rounds=10"])
    exp = Experiment(s)
    rec, summary = exp.run(Config("ripple", "pbm"))
    exp.write(run, rec, summary)
    assert [r["period"] for r in summary["periods"]] == [0, 1]
    rep = make_report(run)
    assert run / "report" / "periods.png" in rep.plots and (run / "report" / "periods.png").stat().st_size > 0


def test_a_finished_runs_events_are_read_anew_per_pass_and_only_the_kinds_it_reports(tmp_path) -> None:
    """A report reads a finished run's trace records lazily, once per table or plot, decoding only
    the kinds it counts (a long run's records do not fit in memory as dicts); a cut line is skipped."""
    from uavrel.report import REPORT_KINDS, RunEvents

    (tmp_path / "trace").mkdir()
    (tmp_path / "trace" / "uav-001.jsonl").write_bytes(
        b'{"ev":"sent","uav":1,"type":"state","bytes":10}\n{"ev":"state","uav":1}\n{"ev":"recv","uav":1,"ty')
    evs = RunEvents(tmp_path, REPORT_KINDS)
    assert not isinstance(evs, list)
    first, again = list(evs), list(evs)
    assert first == again == [{"ev": "sent", "uav": 1, "type": "state", "bytes": 10, "_file": "uav-001"}]
    assert [e["ev"] for e in RunEvents(tmp_path)] == ["sent", "state"]
