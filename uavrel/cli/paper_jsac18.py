"""`uavrel paper jsac18-fig7|jsac18-table3|jsac18-table4|jsac18-fig10`: the 2018 paper's experiments.

Registered on the ``uavrel paper`` group by :func:`register` (cli/paper.py); a thin edge over
:mod:`uavrel.paper.jsac18`: parse the options, run (or read from the cache) with a progress bar
over the trials, print the markdown section, write it and the PNG to --out (and, with
--write-docs, into docs/RESULTS.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from uavrel.cli.common import FLAG, Command

HELP = {
    "jsac18-fig7": "2018 paper, Fig. 7: static error against R (8 radii, sigma 1 2 5) and its CDF at "
                   "R = 40 and 50 m, 50 nodes; published WCS/ARAP/SDP/EKF and the +SMACOF variants; PNG too.",
    "jsac18-table3": "2018 paper, Table III: tracking error over all 100 slots in the four (R, sigma) "
                     "settings, WCKF's improvement over the best baseline beside the paper's (published "
                     "baselines, then our refined ones).",
    "jsac18-table4": "2018 paper, Table IV: as jsac18-table3 over slots 50-100 (the sparser half).",
    "jsac18-fig10": "2018 paper, Fig. 10: tracking error over the slots per setting; PNG too.",
}
NAMING = ("The 2018 paper's (Wang et al., JSAC 2018) experiments are named jsac18-<its table or figure "
          "number>; the others are the 2023 paper's.")


def _floats(text: str, what: str) -> tuple[float, ...]:
    from uavrel.cli.common import UserError

    try:
        vals = tuple(float(x) for x in text.replace(" ", ",").split(",") if x.strip())
    except ValueError:
        raise UserError(f"{what} {text!r}: comma-separated numbers, e.g. 40,50") from None
    return vals


def _pairs(text: str) -> tuple[tuple[float, float], ...]:
    from uavrel.cli.common import UserError

    try:
        return tuple((float(a), float(b)) for a, b in (p.split(":") for p in text.split(",") if p.strip()))
    except ValueError:
        raise UserError(f"--settings {text!r}: R:sigma pairs, e.g. 55:1,45:5") from None


#: the paper group's progress display (cli/paper.py hands it over in :func:`register`)
_PROGRESS = None


def _run(name: str, runs, regime, controls, settings, radii, sigmas, slots, uavs, nodes, seed, workers,
         out: Path, write_docs: bool, docs_file, quiet: bool, cached_only: bool = False) -> None:
    from uavrel.cli.common import UserError, publish_result
    from uavrel.paper.jsac18 import Jsac18Error, Jsac18Options, run, write_outputs
    from uavrel.paper.jsac18_runs import default_workers

    o = Jsac18Options(runs=runs, regime=regime, controls=controls, settings=_pairs(settings),
                      radii=_floats(radii, "--radii"), sigmas=_floats(sigmas, "--sigmas"), slots=slots,
                      uavs=uavs, nodes=nodes, seed=seed, workers=workers or default_workers(),
                      cached_only=cached_only)
    try:
        with _PROGRESS(not quiet) as prog:
            res = run(name, o, out, events=prog)
    except Jsac18Error as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
    publish_result(res, out, write_outputs, write_docs, docs_file, "trials")


def register(app: typer.Typer, progress) -> None:
    """Add the jsac18-* commands to the ``uavrel paper`` group (and say how they are named);
    ``progress(enabled)`` is the group's progress display (a context manager and event callback)."""
    global _PROGRESS
    _PROGRESS = progress
    app.info.help = f"{app.info.help or ''} {NAMING}".strip()
    for name, doc in HELP.items():
        app.command(name, help=doc, cls=Command)(_make(name))


def _make(name: str):
    def cmd(runs: Annotated[int, typer.Option("--runs", help="tracking runs, or static topologies, "
                                                             "per setting (the paper: 30 runs; 200 topologies)")] = 30,
            regime: Annotated[str, typer.Option("--regime", help="tracking motion: expanding (the paper's, "
                                                                 "scenarios/formation/jsac18-expanding.yaml), fast "
                                                                 "(jsac18-fast.yaml) or a regime file")] = "expanding",
            controls: Annotated[bool, typer.Option("--controls/--no-controls", metavar=FLAG, help="give the filters each "
                                                   "UAV's commanded acceleration (eq. 12's B u)")] = False,
            settings: Annotated[str, typer.Option("--settings", help="tracking R:sigma pairs (m)")] = "55:1,55:5,45:1,45:5",
            radii: Annotated[str, typer.Option("--radii", help="static ranging radii (m)")] = "40,45,50,55,60,65,70,75",
            sigmas: Annotated[str, typer.Option("--sigmas", help="static range noise sigmas (m)")] = "1,2,5",
            slots: Annotated[Optional[int], typer.Option("--slots", help="fewer slots than the regime's (a reduced run)")] = None,
            uavs: Annotated[Optional[int], typer.Option("--uavs", help="fewer UAVs than the regime's (a reduced run)")] = None,
            nodes: Annotated[int, typer.Option("--nodes", help="static nodes (the paper: 50)")] = 50,
            seed: Annotated[int, typer.Option("--seed", help="base seed of every generator")] = 2018,
            workers: Annotated[Optional[int], typer.Option("--workers", help="worker processes (default "
                                                           "UAVREL_WORKERS or min(2, CPUs))")] = None,
            out: Annotated[Path, typer.Option("--out", help="folder for the markdown, PNG and the result cache (cache/)")] = Path("runs/paper"),
            write_docs: Annotated[bool, typer.Option("--write-docs", metavar=FLAG, help="also write/replace this experiment's "
                                                     "section of the results document (--docs-file)")] = False,
            docs_file: Annotated[Optional[Path], typer.Option("--docs-file", help="results document (default "
                                                              "docs/RESULTS.md of the checkout)")] = None,
            quiet: Annotated[bool, typer.Option("--quiet", "-q", metavar=FLAG, help="no progress display")] = False,
            cached_only: Annotated[bool, typer.Option("--cached-only", metavar=FLAG, help="tabulate the trials the cache "
                                                      "holds and run none (a partial table, marked so)")] = False) -> None:
        _run(name, runs, regime, controls, settings, radii, sigmas, slots, uavs, nodes, seed, workers,
             out, write_docs, docs_file, quiet, cached_only)

    return cmd
