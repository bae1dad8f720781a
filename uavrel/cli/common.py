"""What every command module of the CLI shares: the user-mistake exception and scenario loading.

Kept apart from :mod:`uavrel.cli.app` (which mounts the command modules) so that the command
modules do not import the module that imports them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from uavrel.scenario import load_scenario


class UserError(Exception):
    """A mistake of the user's, reported in one line with exit code 2."""


SetOpt = Annotated[Optional[list[str]], typer.Option("--set", help="override a scenario field: KEY=VALUE (repeatable)")]


def scheme_overrides(scheme: str | None, model: str | None) -> list[str]:
    """--scheme / --model as scenario overrides (validated with the rest of the scenario)."""
    return ([f"estimation.scheme={scheme}"] if scheme is not None else []) + (
        [f"estimation.model={model}"] if model is not None else [])


def _load(path: Path, seed: int | None, overrides: list[str] | None, extra: list[str] = ()):  # noqa: B006
    ov = list(overrides or []) + list(extra)
    if seed is not None:
        ov.append(f"seed={seed}")
    # an error in a field set on the command line names the option the user typed
    labels = {f"seed={seed}": f"--seed {seed}"}
    for x in extra:
        key, _, val = x.partition("=")
        labels[x] = {"estimation.scheme": f"--scheme {val}", "estimation.model": f"--model {val}"}.get(key, f"--set {x}")
    return load_scenario(path, ov, labels)
