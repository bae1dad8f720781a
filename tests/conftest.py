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
