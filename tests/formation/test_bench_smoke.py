"""Reduced benchmarks through the CLI (few runs, small n); resumability; bad input."""

from __future__ import annotations


from pathlib import Path

from typer.testing import CliRunner

from uavrel.cli.formation import app
from uavrel.formation.bench import StaticSettings, read_jsonl, static_trial, MethodConfigs

runner = CliRunner()


def test_static_bench_writes_tables_and_resumes(tmp_path):
    args = ["bench", "static", "--runs", "2", "--radii", "60", "--sigmas", "1", "--nodes", "14",
            "--out", str(tmp_path)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "| wcs | arap |" in res.output.replace("  ", " ")      # the compact terminal table
    assert "wcs_mean_err_m" in (tmp_path / "static_mean_error.md").read_text()   # the full one
    lines = (tmp_path / "static" / "R60_s1.jsonl").read_text().splitlines()
    assert len(lines) == 2
    for name in ("static_mean_error.md", "static_mean_error.csv", "static_mean_vs_R.png"):
        assert (tmp_path / name).exists()
    res = runner.invoke(app, args)                  # resume: nothing recomputed
    assert res.exit_code == 0
    assert (tmp_path / "static" / "R60_s1.jsonl").read_text().splitlines() == lines


def test_tracking_and_runtime_bench(tmp_path):
    res = runner.invoke(app, ["bench", "tracking", "--runs", "1", "--slots", "4", "--uavs", "8",
                              "--settings", "55:1", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    rec = read_jsonl(tmp_path / "tracking" / "R55_s1.jsonl")[0]
    assert set(rec["per_slot"]) >= {"wckf", "wckf+refined", "arap", "ekf", "sdp", "arap+smacof",
                                    "ekf+smacof", "sdp+smacof"} and len(rec["per_slot"]["wckf"]) == 4
    assert "regime expanding (dt = 0.25 s), controls off" in res.output
    assert (tmp_path / "tracking_table3.md").exists() and (tmp_path / "tracking_error_vs_slot.png").exists()
    res = runner.invoke(app, ["bench", "runtime", "--runs", "1", "--sizes", "20", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "wcs_time_s" in (tmp_path / "runtime.md").read_text()
    assert "wcs_not_slower_median" in (tmp_path / "runtime.md").read_text()


def test_trials_are_deterministic():
    s = StaticSettings(n=12, methods=("wcs", "arap"))
    a = static_trial(s, 60, 1, 3, MethodConfigs())
    b = static_trial(s, 60, 1, 3, MethodConfigs())
    assert a["errors"] == b["errors"]


def test_bad_input_is_a_one_line_error(tmp_path):
    res = runner.invoke(app, ["bench", "static", "--methods", "wcs,magic", "--out", str(tmp_path)])
    assert res.exit_code != 0 and "unknown method" in res.output
    res = runner.invoke(app, ["bench", "tracking", "--settings", "55-1", "--out", str(tmp_path)])
    assert res.exit_code != 0 and "--settings" in res.output
    res = runner.invoke(app, ["bench", "static", "--runs", "0", "--out", str(tmp_path)])
    assert res.exit_code != 0


def test_resuming_with_other_settings_is_refused(tmp_path):
    base = ["bench", "static", "--runs", "1", "--radii", "60", "--sigmas", "1", "--methods", "arap",
            "--out", str(tmp_path)]
    assert runner.invoke(app, base + ["--nodes", "10"]).exit_code == 0
    res = runner.invoke(app, base + ["--nodes", "11"])
    assert res.exit_code != 0 and "other settings" in res.output


def test_static_output_says_where_its_files_went_and_explains_the_rigid_counts(tmp_path):
    """Issue 18: no cvxpy warning, every written file (PNGs too) named, and the rigid-set node
    column that can exceed the node count explained, with a distinct count that cannot."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = runner.invoke(app, ["bench", "static", "--runs", "2", "--radii", "75", "--sigmas", "1",
                                  "--nodes", "24", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "may be inaccurate" not in res.output
    assert not [w for w in caught if "inaccurate" in str(w.message)]
    wrote = next(x for x in res.output.splitlines() if x.startswith("wrote: "))
    paths = [p.strip() for p in wrote[len("wrote: "):].split(",")]
    assert any(p.endswith(".png") for p in paths)
    assert all(Path(p).exists() for p in paths)
    md = (tmp_path / "static_mean_error_rigid_sets.md").read_text()
    assert "rigid_sets_memberships" in md and "can exceed the node count" in md
    header = [c.strip() for c in md.splitlines()[0].strip("|").split("|")]
    rows = [[c.strip() for c in x.strip("|").split("|")] for x in md.splitlines()[2:] if x.startswith("|")]
    assert rows
    for row in rows:
        distinct = float(row[header.index("rigid_sets_distinct_nodes")])
        assert distinct <= float(row[header.index("lcc_nodes")])
        assert float(row[header.index("rigid_sets_memberships")]) >= distinct
    recs = read_jsonl(tmp_path / "static" / "R75_s1.jsonl")
    assert all(r["n_rigid_distinct"] <= r["n_lcc"] <= 24 for r in recs)
