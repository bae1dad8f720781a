"""`uavrel paper table1|table2|table3|fig9|fig12|fig13|fig14`: the 2023 paper's section VI experiments.

Thin edge over :mod:`uavrel.paper`: parse the options, run (or read from the cache) with a
progress bar over the runs, print the markdown section and write it to --out (and, with
--write-docs, into docs/RESULTS.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from uavrel.cli.common import FLAG, Command, Group

MULTI = ("--seeds", "--sizes")


class _Experiments(Group):
    """An unknown experiment is a user's mistake: one line, exit 2 (not a usage box)."""

    def resolve_command(self, ctx, args):
        if args and not args[0].startswith("-") and self.get_command(ctx, args[0]) is None:
            from uavrel.cli.common import UserError

            raise UserError(f"unknown experiment {args[0]!r}; choose from {', '.join(self.list_commands(ctx))}")
        return super().resolve_command(ctx, args)


class _MultiValue(Command):
    """``--seeds 1 2 3 4`` (several values after one option) as click's ``--seeds 1 --seeds 2 ...``."""

    def parse_args(self, ctx, args):
        out: list[str] = []
        cur: str | None = None
        for k, a in enumerate(args):
            name, eq, val = a.partition("=")
            if name in MULTI:
                cur = name
                if eq:
                    out += [name, val]
                elif k == len(args) - 1:
                    out.append(a)       # no value: click says so
                continue
            if cur is not None and (not a.startswith("-") or a[1:].isdigit()):
                out += [cur, a]
                continue
            cur = None
            out.append(a)
        return super().parse_args(ctx, out)


app = typer.Typer(cls=_Experiments, no_args_is_help=True,
                  help="The 2023 paper's experiments on scenarios/paper-*.yaml, beside the paper's figures.")

SeedsOpt = Annotated[Optional[list[str]], typer.Option(
    "--seeds", metavar="N...", help="seeds: --seeds 1 2 3 4 (default 1 2 3 4)", show_default=False)]
SizesOpt = Annotated[Optional[list[str]], typer.Option(
    "--sizes", metavar="N...", help="swarm sizes, each with a scenarios/paper-N.yaml: --sizes 5 10 20 100 "
                    "(default: the paper's for the experiment)", show_default=False)]
OutOpt = Annotated[Path, typer.Option("--out", metavar="DIR", help="folder for the markdown, PNG and the result cache (cache/)")]
SetOpt = Annotated[Optional[list[str]], typer.Option("--set", metavar="KEY=VALUE", help="override a scenario field (repeatable)")]
DocsOpt = Annotated[bool, typer.Option("--write-docs", metavar=FLAG, help="also write/replace this experiment's section of the "
                                                            "results document (--docs-file)")]
DocsFileOpt = Annotated[Optional[Path], typer.Option("--docs-file", help="results document (default docs/RESULTS.md "
                                                                         "of the uavrel checkout)")]
ScenOpt = Annotated[Optional[Path], typer.Option("--scenarios", help="folder of paper-N.yaml (default: the "
                                                                     "checkout's scenarios/)")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", metavar=FLAG, help="no progress display")]


def _ints(vals: list[str] | None, what: str) -> list[int] | None:
    from uavrel.cli.common import UserError

    if not vals:
        return None
    out = []
    for v in vals:
        for tok in v.replace(",", " ").split():
            try:
                out.append(int(tok))
            except ValueError:
                raise UserError(f"{what} {tok!r}: not a whole number") from None
    return out


class _Progress:
    """A rich progress bar over the runs; the running one's phase, round and virtual time beside it."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.prog = None
        self.task = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.prog = Progress(TextColumn("[bold]runs"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                                 TextColumn("{task.description}"), console=Console(stderr=True), transient=True)
            self.prog.__enter__()
        return self

    def __exit__(self, *exc):
        if self.prog is not None:
            self.prog.__exit__(*exc)

    def __call__(self, kind: str, info: dict) -> None:
        if self.prog is None:
            return
        if kind == "plan":
            self.task = self.prog.add_task("", total=info["total"], completed=info["cached"])
        elif kind == "start":
            self.prog.update(self.task, description=info["label"])
        elif kind == "phase":
            self.prog.update(self.task, description=(
                f"{info['label']}: {info['config']} {info['kind']} phase {info['phase']} round {info['round']} "
                f"running {info['running']}/{info['n']} virtual {info['virtual_ms']:.1f} ms"))
        elif kind == "done":
            self.prog.advance(self.task)


def _run(experiment: str, seeds, sizes, out: Path, set_, write_docs: bool, docs_file, scenarios, quiet: bool) -> None:
    from uavrel.cli.common import UserError, publish_result
    from uavrel.paper import SCENARIO_DIR, PaperError, run_paper, write_outputs

    try:
        with _Progress(not quiet) as prog:
            res = run_paper(experiment, _ints(sizes, "--sizes"), _ints(seeds, "--seeds"), list(set_ or []), out,
                            scenarios or SCENARIO_DIR, events=prog)
    except PaperError as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
    publish_result(res, out, write_outputs, write_docs, docs_file, "runs")


def _command(name: str, doc: str):
    @app.command(name, cls=_MultiValue, help=doc)
    def cmd(seeds: SeedsOpt = None, sizes: SizesOpt = None, out: OutOpt = Path("runs/paper"), set_: SetOpt = None,
            write_docs: DocsOpt = False, docs_file: DocsFileOpt = None, scenarios: ScenOpt = None,
            quiet: QuietOpt = False) -> None:
        _run(name, seeds, sizes, out, set_, write_docs, docs_file, scenarios, quiet)

    return cmd


_command("table1", "Table I: mean NBM and PBM local-graph edges per UAV by type and build time (sizes 10 20 100).")
_command("table2", "Table II: RMSE over all UAVs, determined counts and iteration time under both accountings "
                   "for centralized, PBM parallel / sequential / RIPPLE, DGS and ASAPP (sizes 5 10 20 100).")
_command("fig9", "Fig. 9: error against iteration virtual time per scheme (20 UAVs); PNG too.")
_command("fig12", "Fig. 12: iteration packets per UAV per scheme against swarm size; PNG too.")
_command("table3", "Table III: PBM + RIPPLE with UWB, detection or common view absent, as the sensor off and as "
                   "the edge type left out of the graphs (size 10); PNG too.")
_command("fig13", "Fig. 13: 20 UAVs under Brownian motion over 20 periods, NBM and PBM + RIPPLE: edges per UAV "
                  "against mean inter-UAV distance and error per period beside the centralized; PNG too.")
_command("fig14", "Fig. 14: PBM + RIPPLE error and convergence against k GNSS-initialised UAVs, the fixes as "
                  "initial values and also as priors (size 20); PNG too.")

# the 2018 paper's experiments, jsac18-* (their own module)
from uavrel.cli.paper_jsac18 import register as _register_jsac18  # noqa: E402

_register_jsac18(app, _Progress)
