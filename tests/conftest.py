"""Shared fixtures: small scenarios built in memory."""

from __future__ import annotations


from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads()

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from uavrel.scenario import Scenario, load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="session")
def quickstart() -> Scenario:
    return load_scenario(SCENARIOS / "quickstart.yaml")


@pytest.fixture(scope="session")
def synthetic_sim_run(tmp_path_factory) -> Path:
    """One finished ``uavrel sim`` run of synthetic-quickstart, shared by the tests that read a
    finished run directory (the report, its plots, the partial-trace summary); tests that change
    the directory copy it first."""
    from typer.testing import CliRunner

    from uavrel.cli import app

    out = tmp_path_factory.mktemp("synthetic-sim") / "run"
    r = CliRunner().invoke(app, ["sim", str(SCENARIOS / "synthetic-quickstart.yaml"), "-q", "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out
