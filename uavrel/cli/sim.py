"""``uavrel sim``: the in-process reference executor, one configuration or ``--compare``."""

from __future__ import annotations

import contextlib
import json
from datetime import datetime
from pathlib import Path
from typing import Annotated, Optional

import typer

from uavrel.cli.common import (FLAG, Command, FormatOpt, ModelOpt, OutOpt, SeedOpt, SetOpt, UserError, _load, check_format,
                               scheme_opt, scheme_overrides)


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


def sim(
    scenario: Annotated[Path, typer.Argument(metavar="SCENARIO", help="scenario YAML file")],
    scheme: Annotated[Optional[str], scheme_opt("sequential | parallel | ripple | centralized | dgs | asapp")] = None,
    model: ModelOpt = None,
    seed: SeedOpt = None,
    set_: SetOpt = None,
    out: OutOpt = None,
    compare: Annotated[bool, typer.Option("--compare", metavar=FLAG,
                                          help="run every scheme and model on the same measurements")] = False,
    only: Annotated[Optional[str], typer.Option("--only", metavar="S1,S2", help="with --compare: only these schemes "
                                                "(e.g. centralized,ripple; DGS on 100 UAVs takes minutes)")] = None,
    variants: Annotated[bool, typer.Option("--variants", metavar=FLAG, help="with --compare: also the variants beyond "
                                           "the paper (coarse correction, global stop, polish, ...)")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", metavar=FLAG, help="no progress display")] = False,
    save_images: Annotated[bool, typer.Option("--save-images", metavar=FLAG, help="rendered front end: each UAV's "
                                              "image and the inlier matches of each common-view edge into "
                                              "RUN_DIR/report/")] = False,
    fmt: FormatOpt = "table",
) -> None:
    """Run the in-process reference executor and print what it estimated.

    All nodes run in one process with their messages in memory. The table gives each UAV's 6-DOF
    pose estimate (in UAV 1's body frame) against the truth, the radio cost, message latency and
    virtual and wall time. Terms: docs/GLOSSARY.md."""
    from uavrel.cli.output import print_compare, print_summary, progress_display
    from uavrel.experiment import Config, Experiment, compare_configs

    check_format(fmt)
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
        print_compare(results, fmt)
    else:
        print_summary(results[configs[0].name], run, fmt)
    to_stderr = fmt != "table"          # stdout holds only the table
    if save_images:
        from uavrel.inspect_images import save_images as _save_images

        typer.echo(_save_images(s, run, exp.suite).note, err=to_stderr)
    typer.echo(f"run directory: {run}", err=to_stderr)
    if not compare and not results[configs[0].name]["converged"]:
        typer.echo(results[configs[0].name].get("verdict") or "did not converge", err=True)
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Mount ``sim`` on the main ``uavrel`` app."""
    app.command("sim", cls=Command)(sim)
