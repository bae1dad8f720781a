"""A user's mistake on the command line: one line naming what they typed, exit 2, nothing left
behind (issue 18's error paths)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from uavrel import cli

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = ROOT / "scenarios" / "quickstart.yaml"


def run(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    """``uavrel ARGS`` in this process: (exit code, stdout, stderr)."""
    monkeypatch.setattr(sys, "argv", ["uavrel", *args])
    try:
        cli.main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_a_binary_file_as_scenario_is_one_line(monkeypatch, capsys) -> None:
    code, _, err = run(monkeypatch, capsys, "scenario", "validate", sys.executable)
    assert code == 2 and "not a text file" in one_line(err)


def test_a_directory_as_scenario_is_one_line(monkeypatch, capsys, tmp_path) -> None:
    code, _, err = run(monkeypatch, capsys, "scenario", "validate", str(tmp_path))
    assert code == 2 and "is a directory" in one_line(err)


def test_validate_refuses_what_sim_cannot_place(monkeypatch, capsys, tmp_path) -> None:
    # an empty file: every default, and the default box is too wide for the default radio range
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    code, _, err = run(monkeypatch, capsys, "scenario", "validate", str(empty))
    assert code == 2 and one_line(err).startswith(f"error: {empty}: formation:")


def test_a_failed_sim_leaves_no_empty_run_directory(monkeypatch, capsys, tmp_path) -> None:
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    out = tmp_path / "run"
    code, _, err = run(monkeypatch, capsys, "sim", str(empty), "-q", "--out", str(out))
    assert code == 2 and "formation" in one_line(err)
    assert not out.exists()


@pytest.mark.parametrize("args, blamed", [
    (["--set", "n_uavs=1"], "error: --set n_uavs=1: field 'n_uavs'"),
    (["--set", "network.loss=abc"], "error: --set network.loss=abc: field 'network.loss'"),
    (["--scheme", "foo"], "error: --scheme foo: field 'estimation.scheme'"),
    (["--seed", "-3"], "error: --seed -3: field 'seed'"),
])
def test_an_error_in_an_option_names_the_option_not_the_file(monkeypatch, capsys, tmp_path, args, blamed) -> None:
    code, _, err = run(monkeypatch, capsys, "sim", str(QUICKSTART), "-q", "--out", str(tmp_path / "r"), *args)
    assert code == 2 and one_line(err).startswith(blamed), err


def test_swarm_up_lists_only_the_schemes_a_swarm_runs(monkeypatch, capsys, tmp_path) -> None:
    code, _, err = run(monkeypatch, capsys, "swarm", "up", str(QUICKSTART), "--scheme", "foo",
                       "--out", str(tmp_path / "r"))
    line = one_line(err)
    assert code == 2 and "ripple" in line and "the swarm runs parallel, sequential, ripple" in line
    assert not (tmp_path / "r").exists()


def test_swarm_up_names_its_spawn_modes(monkeypatch, capsys, tmp_path) -> None:
    code, _, err = run(monkeypatch, capsys, "swarm", "up", str(QUICKSTART), "--spawn", "vfork",
                       "--out", str(tmp_path / "r"))
    assert code == 2 and one_line(err) == "error: --spawn 'vfork': expected one of exec, fork"
    assert not (tmp_path / "r").exists()


def test_version(monkeypatch, capsys) -> None:
    code, out, _ = run(monkeypatch, capsys, "--version")
    assert code == 0 and out.startswith("uavrel ")


def test_report_on_a_file_says_it_is_a_file(monkeypatch, capsys, tmp_path) -> None:
    f = tmp_path / "summary.json"
    f.write_text("{}")
    code, _, err = run(monkeypatch, capsys, "report", str(f))
    assert code == 2 and "a file, not a run directory" in one_line(err)


def test_an_agent_with_a_bad_argument_leaves_no_logs_behind(tmp_path) -> None:
    import subprocess

    r = subprocess.run([sys.executable, "-m", "agents.uav", "--run-id", "nope", "--uav", "1", "--connect",
                        "tcp/127.0.0.1:1", "--run-dir", str(tmp_path), "--no-parent-watch"],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 2 and "no credentials file" in one_line(r.stderr)
    assert list(tmp_path.iterdir()) == []


def test_a_zenoh_error_is_shown_without_its_rust_source_location() -> None:
    from uavrel.net.zenoh_bus import zenoh_message

    raw = "Unable to connect to any of [Single(tcp/127.0.0.1:1)]!  at /root/.cargo/git/zenoh/src/net/orchestrator.rs:447."
    assert zenoh_message(Exception(raw)) == "Unable to connect to any of [Single(tcp/127.0.0.1:1)]!"


def test_compare_only_runs_the_schemes_named(monkeypatch, capsys, tmp_path) -> None:
    import json

    synth = ROOT / "scenarios" / "synthetic-quickstart.yaml"
    code, _, err = run(monkeypatch, capsys, "sim", str(synth), "--compare", "--only", "centralized,ripple", "-q",
                       "--set", "n_uavs=6", "--out", str(tmp_path / "r"))
    assert code == 0, err
    assert sorted(json.loads((tmp_path / "r" / "compare.json").read_text())) == ["centralized", "ripple-nbm", "ripple-pbm"]
    code, _, err = run(monkeypatch, capsys, "sim", str(synth), "--compare", "--only", "foo", "-q",
                       "--out", str(tmp_path / "r2"))
    assert code == 2 and "--only foo: expected a comma-separated subset of" in one_line(err)
    assert not (tmp_path / "r2").exists()
