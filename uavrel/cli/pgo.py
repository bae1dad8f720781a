"""``uavrel pgo``: a scheme on a g2o pose graph split into robots (BASELINES.md 7.3)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from uavrel.cli.common import FLAG, Command, UserError


def register(app: typer.Typer) -> None:
    app.command("pgo", cls=Command)(pgo)


def pgo(
    file: Annotated[Path, typer.Argument(help="3-D g2o pose graph (VERTEX_SE3:QUAT, EDGE_SE3:QUAT)")],
    robots: Annotated[int, typer.Option("--robots", help="split the poses into this many robots (contiguous indices)")] = 5,
    scheme: Annotated[str, typer.Option(help="dgs | asapp | centralized")] = "dgs",
    as_json: Annotated[bool, typer.Option("--json", metavar=FLAG, help="print one JSON object")] = False,
    weights: Annotated[str, typer.Option(help="DGS weights: unit (reference default) | information (kappa, tau)")] = "unit",
    eta_r: Annotated[float, typer.Option(help="DGS rotation-stage threshold")] = 0.1,
    eta_p: Annotated[float, typer.Option(help="DGS pose-stage threshold")] = 0.1,
    max_sweeps: Annotated[int, typer.Option(help="DGS sweeps per stage at most")] = 1000,
    gamma: Annotated[float, typer.Option(help="DGS relaxation: 1 is DGS (published default); another value in (0, 2) is "
                                         "the over-relaxed variant DSOR")] = 1.0,
    fast_forward: Annotated[bool, typer.Option("--fast-forward", metavar=FLAG,
                                               help="DGS: compute the sweeps after the last flagged update by "
                                               "powers of their map (same sweeps, packets and states up to "
                                               "rounding; for small eta on large graphs)")] = False,
    step: Annotated[float, typer.Option(help="ASAPP step size gamma")] = 5e-4,
    rate_hz: Annotated[float, typer.Option("--rate", help="ASAPP Poisson clock rate lambda (Hz)")] = 1000.0,
    duration_s: Annotated[float, typer.Option("--duration", help="ASAPP virtual time budget (s)")] = 5.0,
    loss: Annotated[float, typer.Option(help="ASAPP message loss probability")] = 0.0,
    seed: Annotated[int, typer.Option(help="ASAPP clocks, losses and lifting matrix")] = 0,
    rank: Annotated[int, typer.Option(help="ASAPP relaxation rank r (5: the ASAPP experiments; 3: O(3))")] = 5,
    precondition: Annotated[bool, typer.Option("--precondition", metavar=FLAG,
                                               help="ASAPP variant (ours): steps preconditioned by each robot's "
                                               "(Q_aa + 0.1 I)^-1, dpgo's RGD preconditioner")] = False,
    stop_at_cost: Annotated[float, typer.Option(help="ASAPP monitor: stop once the rounded SE-Sync cost is at most "
                                                "this (0: off)")] = 0.0,
    check: Annotated[float, typer.Option(help="ASAPP monitor: virtual seconds between scorings")] = 0.1,
    progress: Annotated[bool, typer.Option("--progress", metavar=FLAG,
                                           help="ASAPP: print each of the monitor's scorings to stderr as the run "
                                           "goes (every --check virtual s)")] = False,
) -> None:
    """Run DGS, ASAPP or the centralized solve on a split pose graph; print f (SE-Sync convention)."""
    from uavrel.baselines.asapp import AsappParams
    from uavrel.baselines.dgs import DgsParams
    from uavrel.baselines.linear_gs import GsParams
    from uavrel.baselines.pgo import run_pgo
    from uavrel.baselines.posegraph import from_g2o
    from uavrel.graph.g2o import read_g2o

    if not file.is_file():
        raise UserError(f"{file}: no such file")
    try:
        dgs = DgsParams(GsParams(eta=eta_r, max_sweeps=max_sweeps, gamma=gamma, fast_forward=fast_forward),
                        GsParams(eta=eta_p, max_sweeps=max_sweeps, gamma=gamma, fast_forward=fast_forward), weights)
        asapp = AsappParams(step=step, rate_hz=rate_hz, duration_s=duration_s, loss=loss, seed=seed, rank=rank,
                            precondition=precondition, target_cost=stop_at_cost, check_s=check)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    try:
        g = read_g2o(file)
    except ValueError as exc:       # a malformed line: read_g2o names the file and the line
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"{file}: {exc.strerror or exc}") from None
    try:
        pg = from_g2o(g)
    except ValueError as exc:       # the graph's own errors (no edges, an edge without its vertex)
        raise UserError(f"{file}: {exc}") from None
    try:
        res = run_pgo(pg, robots, scheme, file=str(file), dgs=dgs, asapp=asapp,
                      on_check=_print_check if progress else None)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if as_json:
        typer.echo(json.dumps(res.to_dict()))
        return
    typer.echo(f"{file.name}: {res.poses} poses, {res.edges} edges, {robots} robots, scheme {scheme}")
    typer.echo(f"  cost f (SE-Sync)   {res.cost:.6g}")
    typer.echo(f"  iterations         {res.iterations}")
    typer.echo(f"  packets per robot  {res.packets_per_robot:.1f} ({res.bytes_per_robot:.0f} bytes)")
    typer.echo(f"  virtual time       {res.virtual_time_ms:.1f} ms")
    if scheme == "dgs":
        d = res.detail

        def how(stage: str) -> str:
            end = "threshold" if d[f"{stage}_converged"] else "--max-sweeps"
            floor = ", its change at rounding above the threshold" if d[f"{stage}_at_floor"] else ""
            return f"{stage} after {d[f'{stage}_sweeps']} sweeps ({end}{floor})"
        typer.echo(f"  DGS stopped        {how('rotation')}, {how('pose')}")
    if scheme == "asapp":
        d = res.detail
        why = {"target": f"the monitor's scoring reached --stop-at-cost {stop_at_cost:g}",
               "duration": f"--duration {duration_s:g} s of ASAPP's clock ran out"}.get(d["stop"], d["stop"])
        typer.echo(f"  ASAPP stopped      after {d['asapp_virtual_time_s']:g} virtual s: {why}")


def _print_check(virtual_s: float, cost: float) -> None:
    """One line per monitor scoring of a long ASAPP run, on stderr so ``--json`` stays one object."""
    typer.echo(f"ASAPP {virtual_s:.6g} virtual s: f = {cost:.9g}", err=True)
