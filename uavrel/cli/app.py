"""The ``uavrel`` command line: the root app, its entry point, and where each group is mounted.

Each command parses its input, builds typed objects, calls one library function and maps
known errors to exit codes: 2 for a user's mistake (bad scenario, bad option, unusable
output folder), 1 for a run that did not converge, 0 otherwise. One module per command group
lives beside this one; :func:`main` turns a user's mistake into one line on stderr.
"""

from __future__ import annotations

import sys
from typing import Annotated

import typer

# Small dense problems are many times slower with multithreaded BLAS (DESIGN.md); pin it
# before numpy is imported anywhere below.
from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads()

from uavrel.cli.common import FLAG, Group, UserError  # noqa: E402
from uavrel.scenario import ScenarioError  # noqa: E402

HELP = ("Distributed 6-DOF relative state estimation on an emulated UAV swarm: each UAV's position "
        "and attitude in UAV 1's body frame, from ranges, detections and shared camera views.\n\n"
        "Start with `uavrel sim scenarios/quickstart.yaml`. The terms of the papers the output keeps "
        "(LTI, determined, NBM/PBM, RIPPLE, layers, eq. 15, virtual time) are explained in "
        "docs/GLOSSARY.md.")

app = typer.Typer(cls=Group, add_completion=False, no_args_is_help=True, help=HELP)


def _print_version(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            typer.echo(f"uavrel {version('uavrel')}")
        except PackageNotFoundError:    # run from a source tree that was never installed
            typer.echo("uavrel (not installed)")
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[bool, typer.Option("--version", metavar=FLAG, callback=_print_version, is_eager=True,
                                                help="print the version and exit")] = False) -> None:
    """The root command: only ``--version`` of its own (its help is :data:`HELP`)."""


# --- command groups, one module each ---
from uavrel.cli import formation, paper, pgo, scenario, sim, swarm, vision  # noqa: E402

app.add_typer(scenario.app, name="scenario")    # scenario validate|show
sim.register(app)                               # sim
swarm.register(app)                             # swarm up|router, agent, report
app.add_typer(vision.app, name="vision")        # vision relpose
app.add_typer(formation.app, name="formation")  # formation bench static|tracking|runtime
app.add_typer(paper.app, name="paper")          # paper table1|table2|fig9|fig12
pgo.register(app)                               # pgo FILE.g2o --robots K --scheme dgs|asapp|centralized


def main() -> None:
    """Console entry point: user mistakes become one line on stderr and exit code 2."""
    try:
        rc = app(standalone_mode=False)  # with standalone_mode=False, typer.Exit(n) comes back as n
        if isinstance(rc, int) and rc != 0:
            sys.exit(rc)
    except (ScenarioError, UserError) as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        typer.echo("aborted", err=True)
        sys.exit(130)
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)
    except Exception as exc:  # usage errors of typer's bundled click
        show = getattr(exc, "show", None)
        code = getattr(exc, "exit_code", None)
        if callable(show) and isinstance(code, int):
            show()
            sys.exit(code)
        raise
