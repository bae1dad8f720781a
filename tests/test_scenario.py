from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from uavrel.cli import app
from uavrel.scenario import ScenarioError, load_scenario, parse_scenario, scenario_to_yaml

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", ["quickstart", "synthetic-quickstart", "paper-5", "paper-10", "paper-20", "paper-100",
                                  "sparse-20", "sparse-100", "lattice-100"])
def test_shipped_scenarios_validate(name: str) -> None:
    s = load_scenario(SCENARIOS / f"{name}.yaml")
    assert s.sensors.uwb.range_m == 100 and s.sensors.camera.width == 960 and s.sensors.camera.height == 540
    assert s.sensors.common_view.min_matches == 15


def test_unknown_key_names_file_field_and_suggestion(tmp_path: Path) -> None:
    p = write(tmp_path, "sensors:\n  uwb:\n    sigma: 0.2\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = str(e.value)
    assert str(p) in msg and "sensors.uwb.sigma" in msg and "sigma_m" in msg and "\n" not in msg


def test_wrong_type_and_range(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"n_uavs"):
        load_scenario(write(tmp_path, "n_uavs: many\n"))
    with pytest.raises(ScenarioError, match=r"network.loss.*less than 1"):
        load_scenario(write(tmp_path, "network: {loss: 1.5}\n"))
    with pytest.raises(ScenarioError, match="comm_range_m"):
        parse_scenario({"network": {"comm_range_m": 50}})


def test_not_yaml_and_missing(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(write(tmp_path, "a: [1, 2\n"))
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "nope.yaml")


def test_overrides_apply_and_are_validated() -> None:
    s = parse_scenario({}, overrides=["sensors.uwb.sigma_m=0.2", "network.loss=0.1", "formation.box_m=[10, 20]"])
    assert s.sensors.uwb.sigma_m == 0.2 and s.network.loss == 0.1 and s.formation.box_m == (10.0, 20.0)
    with pytest.raises(ScenarioError, match="KEY=VALUE"):
        parse_scenario({}, overrides=["sensors.uwb.sigma_m"])
    with pytest.raises(ScenarioError, match="unknown field 'sensors.uwb.nope'"):
        parse_scenario({}, overrides=["sensors.uwb.nope=1"])
    # an override that names a section that does not exist is blamed, not the file
    with pytest.raises(ScenarioError, match=r"^--set nonsense\.key=1: unknown field 'nonsense'"):
        parse_scenario({}, source="file.yaml", overrides=["nonsense.key=1"])
    with pytest.raises(ScenarioError, match=r"^--set sensors\.uwb\.nope=1: unknown field 'sensors.uwb.nope'"):
        parse_scenario({}, source="file.yaml", overrides=["sensors.uwb.nope=1"])


def test_show_round_trips() -> None:
    s = load_scenario(SCENARIOS / "quickstart.yaml")
    again = parse_scenario(__import__("yaml").safe_load(scenario_to_yaml(s)))
    assert again == s


def test_cli_validate_exit_codes(tmp_path: Path) -> None:
    bad = write(tmp_path, "n_uavs: -3\n")
    r = subprocess.run([sys.executable, "-m", "uavrel.cli", "scenario", "validate", str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "n_uavs" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    ok = CliRunner().invoke(app, ["scenario", "show", str(SCENARIOS / "quickstart.yaml"), "--set", "seed=7"])
    assert ok.exit_code == 0 and "seed: 7" in ok.output
