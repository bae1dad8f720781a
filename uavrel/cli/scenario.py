"""``uavrel scenario validate|show``: check a scenario file and print it resolved."""

from __future__ import annotations

from pathlib import Path

import typer

from uavrel.cli.common import Command, Group, SetOpt, _load
from uavrel.scenario import ScenarioError, scenario_to_yaml

app = typer.Typer(cls=Group, no_args_is_help=True, help="Validate and inspect scenario files.")


@app.command("validate", cls=Command)
def scenario_validate(file: Path, set_: SetOpt = None) -> None:
    """Check a scenario file; print one line and exit 2 if it is not valid."""
    from uavrel.world.truth import World

    s = _load(file, None, set_)
    try:
        World(s)        # the formation can be placed: what every run does first
    except ScenarioError as exc:
        raise ScenarioError(f"{file}: {exc}") from None
    typer.echo(f"{file}: ok ({s.n_uavs} UAVs, scheme {s.estimation.scheme}, model {s.estimation.model})")


@app.command("show", cls=Command)
def scenario_show(file: Path, set_: SetOpt = None) -> None:
    """Print the resolved scenario (defaults filled in, overrides applied)."""
    typer.echo(scenario_to_yaml(_load(file, None, set_)), nl=False)
