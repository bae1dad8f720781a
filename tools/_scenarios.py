"""Shared by the benchmark tools: a scenario per seed, or one clear line and exit 2."""

from __future__ import annotations

import sys

from uavrel.scenario import Scenario, ScenarioError, load_scenario


def load_seeds(path: str, seeds: list[int], overrides: list[str] = ()) -> dict[int, Scenario]:
    """Every seed's scenario, loaded before any run starts (so a typo costs no half-printed table)."""
    try:
        return {seed: load_scenario(path, [*overrides, f"seed={seed}"]) for seed in seeds}
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
