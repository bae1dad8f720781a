"""What every command module of the CLI shares: the user-mistake exception and scenario loading.

Kept apart from :mod:`uavrel.cli.app` (which mounts the command modules) so that the command
modules do not import the module that imports them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from typer.core import TyperCommand, TyperGroup

from uavrel.scenario import load_scenario


class UserError(Exception):
    """A mistake of the user's, reported in one line with exit code 2."""


#: ``metavar`` of a flag: typer would show its type (``<bool>``) as if it took a value.
FLAG = ""


def _plain_help_option(opt):
    if opt is not None:
        opt.metavar = FLAG      # typer builds --help as a bool option and shows it as `--help <bool>`
    return opt


class Command(TyperCommand):
    """A command whose ``--help`` line shows no value type."""

    def get_help_option(self, ctx):
        return _plain_help_option(super().get_help_option(ctx))


class Group(TyperGroup):
    """A command group whose ``--help`` line shows no value type."""

    def get_help_option(self, ctx):
        return _plain_help_option(super().get_help_option(ctx))

SetOpt = Annotated[Optional[list[str]], typer.Option("--set", metavar="KEY=VALUE",
                                                     help="override a scenario field (repeatable), "
                                                          "e.g. --set network.loss=0.1")]
SeedOpt = Annotated[Optional[int], typer.Option(metavar="N", help="override the scenario's seed",
                                                show_default="the scenario's seed")]
ModelOpt = Annotated[Optional[str], typer.Option(
    metavar="MODEL", help="nbm | pbm (the 2023 paper's two local-graph models; docs/GLOSSARY.md)",
    show_default="the scenario's estimation.model, pbm if it sets none")]
OutOpt = Annotated[Optional[Path], typer.Option(metavar="DIR", help="run directory, new or empty",
                                                show_default="runs/<name>-<time>")]
FormatOpt = Annotated[str, typer.Option("--format", metavar="FORMAT",
                                        help="table (for a terminal) | md | csv | json (the full tables, "
                                             "for a file; the run directory line goes to stderr)")]


def scheme_opt(schemes: str) -> object:
    """--scheme with its choices and where its default comes from."""
    return typer.Option(metavar="SCHEME", help=schemes,
                        show_default="the scenario's estimation.scheme, ripple if it sets none")


def check_format(fmt: str) -> str:
    from uavrel.cli.output import FORMATS

    if fmt not in FORMATS:
        raise UserError(f"--format {fmt}: expected one of {', '.join(FORMATS)}")
    return fmt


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


def publish_result(res, out: Path, write_outputs, write_docs: bool, docs_file: Path | None, noun: str) -> None:
    """What every ``uavrel paper`` verb does with its result (both papers' families): write its files
    into ``out`` (``write_outputs(res, out)`` returns their paths) and, with ``--write-docs``, its
    section of docs/RESULTS.md; then print the markdown, how many ``noun`` came from the cache, and
    the files written. A folder that cannot be written is the user's mistake (one line, exit 2)."""
    from uavrel.paper import REPO_DIR, update_docs

    try:
        written = write_outputs(res, out)
        if write_docs:
            written.append(update_docs(res, docs_file or REPO_DIR / "docs" / "RESULTS.md"))
    except OSError as exc:
        raise UserError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
    typer.echo(res.markdown)
    typer.echo(f"{noun}: {res.runs} ({res.cached} from the cache {out / 'cache'})")
    typer.echo("wrote: " + ", ".join(str(p) for p in written))
