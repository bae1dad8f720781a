"""The ``uavrel`` command line: thin edges over the library.

Each command parses its input, builds typed objects, calls one library function and maps
known errors to exit codes: 2 for a user's mistake (bad scenario, bad option, unusable
output folder), 1 for a run that did not converge, 0 otherwise.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from datetime import datetime
from pathlib import Path
from typing import Annotated, Optional

import typer

# Small dense problems are many times slower with multithreaded BLAS (DESIGN.md); pin it
# before numpy is imported anywhere below.
from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads()

from uavrel.scenario import ScenarioError, load_scenario, scenario_to_yaml  # noqa: E402

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Distributed 6-DOF relative state estimation on an emulated UAV swarm.")
scenario_app = typer.Typer(no_args_is_help=True, help="Validate and inspect scenario files.")
app.add_typer(scenario_app, name="scenario")


def _print_version(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            typer.echo(f"uavrel {version('uavrel')}")
        except PackageNotFoundError:    # run from a source tree that was never installed
            typer.echo("uavrel (not installed)")
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[bool, typer.Option("--version", callback=_print_version, is_eager=True,
                                                help="print the version and exit")] = False) -> None:
    """Distributed 6-DOF relative state estimation on an emulated UAV swarm."""

# --- sub-apps (each group lives in its own module) ---
from uavrel.cli_common import SetOpt, UserError, _load, scheme_overrides  # noqa: E402,F401
from uavrel.cli_swarm import register as _register_swarm  # noqa: E402
_register_swarm(app)  # swarm up / swarm router / agent / report
from uavrel.cli_vision import app as vision_app  # noqa: E402
app.add_typer(vision_app, name="vision")  # vision relpose
from uavrel.cli_formation import app as formation_app  # noqa: E402
app.add_typer(formation_app, name="formation")  # formation bench static|tracking|runtime
from uavrel.cli_paper import app as paper_app  # noqa: E402
app.add_typer(paper_app, name="paper")  # paper table1|table2|fig9|fig12
from uavrel.cli_pgo import register as _register_pgo  # noqa: E402
_register_pgo(app)  # pgo FILE.g2o --robots K --scheme dgs|asapp|centralized


@scenario_app.command("validate")
def scenario_validate(file: Path, set_: SetOpt = None) -> None:
    """Check a scenario file; print one line and exit 2 if it is not valid."""
    from uavrel.world.truth import World

    s = _load(file, None, set_)
    try:
        World(s)        # the formation can be placed: what every run does first
    except ScenarioError as exc:
        raise ScenarioError(f"{file}: {exc}") from None
    typer.echo(f"{file}: ok ({s.n_uavs} UAVs, scheme {s.estimation.scheme}, model {s.estimation.model})")


@scenario_app.command("show")
def scenario_show(file: Path, set_: SetOpt = None) -> None:
    """Print the resolved scenario (defaults filled in, overrides applied)."""
    typer.echo(scenario_to_yaml(_load(file, None, set_)), nl=False)


def _new_run_dir(out: Path | None, name: str) -> Path:
    if out is None:
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / f"{name}-{stamp}"
        k = 1
        while out.exists():
            k += 1
            out = Path("runs") / f"{name}-{stamp}-{k}"
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UserError(f"--out {out}: exists and is not empty; choose a new folder (nothing was overwritten)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create ({exc.strerror})") from None
    return out


@app.command("sim")
def sim(
    scenario: Annotated[Path, typer.Argument(help="scenario YAML file")],
    scheme: Annotated[Optional[str], typer.Option(help="sequential | parallel | ripple | centralized | dgs | asapp")] = None,
    model: Annotated[Optional[str], typer.Option(help="nbm | pbm")] = None,
    seed: Annotated[Optional[int], typer.Option(help="override the scenario's seed")] = None,
    set_: SetOpt = None,
    out: Annotated[Optional[Path], typer.Option(help="run directory (default: runs/<name>-<time>)")] = None,
    compare: Annotated[bool, typer.Option("--compare", help="run every scheme and model on the same measurements")] = False,
    only: Annotated[Optional[str], typer.Option("--only", help="with --compare: only these schemes, comma-separated "
                                                             "(e.g. centralized,ripple; DGS on 100 UAVs takes minutes)")] = None,
    variants: Annotated[bool, typer.Option("--variants", help="with --compare: also the variants beyond the paper "
                                                              "(coarse correction, global stop, polish, ...)")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress display")] = False,
    save_images: Annotated[bool, typer.Option("--save-images", help="rendered front end: each UAV's image and the "
                                                                   "inlier matches of each common-view edge into RUN_DIR/report/")] = False,
) -> None:
    """Run the in-process reference executor (all nodes in one process, messages in memory)."""
    from uavrel.cli_output import print_compare, print_summary, progress_display
    from uavrel.experiment import Config, Experiment, compare_configs

    s = _load(scenario, seed, set_, scheme_overrides(scheme, model))
    if variants and not compare:
        raise UserError("--variants needs --compare (a single variant: --set estimation.coarse=true ...)")
    configs = compare_configs(variants) if compare else [Config(s.estimation.scheme, s.estimation.model)]
    if only is not None:
        if not compare:
            raise UserError("--only needs --compare (a single scheme: --scheme)")
        wanted = [x.strip() for x in only.split(",") if x.strip()]
        known = sorted({c.scheme for c in configs})
        if not wanted or any(w not in known for w in wanted):
            raise UserError(f"--only {only}: expected a comma-separated subset of {', '.join(known)}")
        configs = [c for c in configs if c.scheme in wanted]
    name = f"{s.name}-compare" if compare else f"{s.name}-{configs[0].name}"
    run = _new_run_dir(out, name)
    results: dict[str, dict] = {}
    try:
        with progress_display(enabled=not quiet) as prog:
            exp = Experiment(s, progress=prog)
            for cfg in configs:
                rec, summ = exp.run(cfg)
                target = run / cfg.name if compare else run
                exp.write(target, rec, summ)
                results[cfg.name] = summ
    except BaseException:
        with contextlib.suppress(OSError):     # a run that wrote nothing leaves no empty folder
            run.rmdir()
        raise
    if compare:
        (run / "compare.json").write_text(json.dumps(results, indent=1))
        print_compare(results)
    else:
        print_summary(results[configs[0].name])
    if save_images:
        from uavrel.inspect_images import save_images as _save_images

        typer.echo(_save_images(s, run, exp.suite).note)
    typer.echo(f"run directory: {run}")
    if not compare and not results[configs[0].name]["converged"]:
        typer.echo(results[configs[0].name].get("verdict") or "did not converge", err=True)
        raise typer.Exit(1)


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


if __name__ == "__main__":
    # ``python -m uavrel.cli`` runs this file as __main__, a second copy beside the uavrel.cli
    # that the command modules import: their UserError would not be this copy's, and a user's
    # mistake would print a traceback. Run the imported module's main instead.
    from uavrel.cli import main as _main

    _main()
