"""`uavrel formation ...`: the 2018 paper's benchmarks (static, tracking, runtime).

Thin edge: parse options, build the typed settings, call the runners in
``uavrel.formation.bench`` with a rich progress bar, then print the summary tables that
``uavrel.formation.tables`` wrote into --out (markdown, CSV, PNG). Output folders are
resumable: rerunning with the same --out skips trials already on disk.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(help="Range-only formation tracking (Wang et al., JSAC 2018).",
                  no_args_is_help=True)
bench_app = typer.Typer(help="Reproduce section VII: static | tracking | runtime.",
                        no_args_is_help=True)
app.add_typer(bench_app, name="bench")

OutOpt = Annotated[Path, typer.Option("--out", help="Output folder (resumable).")]
SeedOpt = Annotated[int, typer.Option("--seed", help="Base seed of every generator.")]


def _floats(text: str, name: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise typer.BadParameter(f"{name} must be comma-separated numbers, got {text!r}")
    if not vals or any(v <= 0 for v in vals):
        raise typer.BadParameter(f"{name} must be positive numbers, got {text!r}")
    return vals


def _methods(text: str, allowed: tuple[str, ...]) -> tuple[str, ...]:
    vals = tuple(x.strip().lower() for x in text.split(",") if x.strip())
    bad = [v for v in vals if v not in allowed]
    if bad or not vals:
        raise typer.BadParameter(f"unknown method(s) {bad or text!r}; choose from {', '.join(allowed)}")
    return vals


def _pin_threads() -> None:
    from uavrel.blas import pin_blas_threads

    pin_blas_threads()


def _progress(total: int, label: str):
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)
    prog = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    TimeRemainingColumn())
    return prog, prog.add_task(label, total=total)


def _guard(fn) -> None:
    from uavrel.formation.bench import SettingsMismatch
    try:
        fn()
    except SettingsMismatch as exc:
        raise typer.BadParameter(str(exc))


def _check_runs(runs: int) -> None:
    if runs < 1:
        raise typer.BadParameter("--runs must be at least 1")


@bench_app.command("static")
def static_cmd(
    out: OutOpt = Path("out/formation"),
    runs: Annotated[int, typer.Option("--runs", help="Random topologies per (R, sigma) (paper: 200).")] = 20,
    radii: Annotated[str, typer.Option(help="Ranging radii in metres.")] = "40,45,50,55,60,65,70,75",
    sigmas: Annotated[str, typer.Option(help="Range noise sigmas in metres.")] = "1,2,5",
    nodes: Annotated[int, typer.Option(help="Nodes per topology.")] = 50,
    methods: Annotated[str, typer.Option(help="Methods to run (arap_mds: ARAP from WCS's MDS-MAP start, an ablation).")] = "wcs,arap,sdp,ekf,arap_mds",
    seed: SeedOpt = 2018,
) -> None:
    """Fig. 7: 50 nodes in 300 x 100 x 100 m; mean error per R and CDFs at R = 40, 50."""
    _pin_threads()
    from uavrel.formation.bench import STATIC_METHODS, StaticSettings, run_static
    from uavrel.formation.tables import static_summary
    _check_runs(runs)
    if nodes < 5:
        raise typer.BadParameter("--nodes must be at least 5")
    s = StaticSettings(n=nodes, radii_m=_floats(radii, "--radii"), sigmas_m=_floats(sigmas, "--sigmas"),
                       topologies=runs, seed=seed, methods=_methods(methods, STATIC_METHODS))
    prog, task = _progress(len(s.radii_m) * len(s.sigmas_m) * runs, "static")
    with prog:
        _guard(lambda: run_static(s, out, progress=lambda k: prog.advance(task, k)))
    md, checks = static_summary(out, s.radii_m, s.sigmas_m, s.methods)
    typer.echo(f"\nStatic: mean node error (m) after O(3) alignment, {out}/static_mean_error.md\n")
    typer.echo(md)
    focus = [c for c in checks if c["R"] in (40, 50)]
    if focus and "wcs" in s.methods:
        base = [m for m in ("arap", "sdp", "ekf") if m in s.methods]
        ok = sum(c["wcs"] < min(c[m] for m in base) for c in focus)
        typer.echo(f"WCS below {'/'.join(base).upper()} at R in {{40, 50}}, all component nodes: "
                   f"{ok} of {len(focus)} settings")
        for tag, label in (("rigid", "largest rigid set"), ("rigid_sets", "every rigid set")):
            rig = [c for c in focus if tag in c]
            okr = sum(c[tag]["wcs"] < min(c[tag][m] for m in base) for c in rig)
            typer.echo(f"WCS below {'/'.join(base).upper()} at R in {{40, 50}}, localisable nodes "
                       f"({label}): {okr} of {len(rig)} settings")


@bench_app.command("tracking")
def tracking_cmd(
    out: OutOpt = Path("out/formation"),
    runs: Annotated[int, typer.Option("--runs", help="Runs per (R, sigma) (paper: 30).")] = 5,
    settings: Annotated[str, typer.Option(help="R:sigma pairs.")] = "55:1,55:5,45:1,45:5",
    slots: Annotated[int, typer.Option(help="Time slots of 1 s per run.")] = 100,
    uavs: Annotated[int, typer.Option(help="UAVs.")] = 30,
    methods: Annotated[str, typer.Option(help="Methods to run (wcs = per-slot WCS, iekf = 3-pass IEKF, optional).")] = "wckf,arap,ekf,sdp",
    controls: Annotated[bool, typer.Option("--controls", help="Give both filters each UAV's acceleration (eq. 12's B u).")] = False,
    seed: SeedOpt = 2018,
) -> None:
    """Tables III-IV: 30 UAVs moving randomly (0-20 m/s) in a 100 m cube, 100 slots."""
    _pin_threads()
    from uavrel.formation.bench import TRACK_METHODS, TrackingSettings, run_tracking
    from uavrel.formation.generate import MotionConfig
    from uavrel.formation.tables import tracking_summary
    _check_runs(runs)
    try:
        pairs = tuple((float(a), float(b)) for a, b in (p.split(":") for p in settings.split(",")))
    except ValueError:
        raise typer.BadParameter(f"--settings must look like 55:1,45:5, got {settings!r}")
    ms = _methods(methods, TRACK_METHODS)
    if "wckf" not in ms:
        raise typer.BadParameter("--methods must include wckf")
    if slots < 2 or uavs < 5:
        raise typer.BadParameter("--slots must be >= 2 and --uavs >= 5")
    s = TrackingSettings(settings=pairs, runs=runs, seed=seed, methods=ms, controls=controls,
                         motion=replace(MotionConfig(), slots=slots, n=uavs))
    prog, task = _progress(len(pairs) * runs, "tracking")
    with prog:
        _guard(lambda: run_tracking(s, out, progress=lambda k: prog.advance(task, k)))
    md3, md4, _ = tracking_summary(out, pairs, ms)
    typer.echo("\nTable III: average error over all slots (m); improvement = WCKF vs the best of "
               "ARAP/EKF/SDP, paper 21.6-35.9 %\n")
    typer.echo(md3)
    typer.echo("Table IV: slots 50-100 (m); paper 28-48 %\n")
    typer.echo(md4)


@bench_app.command("runtime")
def runtime_cmd(
    out: OutOpt = Path("out/formation"),
    runs: Annotated[int, typer.Option("--runs", help="Topologies per node count.")] = 5,
    sizes: Annotated[str, typer.Option(help="Node counts.")] = "50,100,200,400",
    methods: Annotated[str, typer.Option(help="Methods to time.")] = "wcs,arap",
    seed: SeedOpt = 2018,
) -> None:
    """Fig. 6: solve time of WCS and ARAP against the node count (constant density)."""
    _pin_threads()
    from uavrel.formation.bench import STATIC_METHODS, RuntimeSettings, run_runtime
    from uavrel.formation.tables import runtime_summary
    _check_runs(runs)
    ns = tuple(int(v) for v in _floats(sizes, "--sizes"))
    s = RuntimeSettings(sizes=ns, topologies=runs, seed=seed, methods=_methods(methods, STATIC_METHODS))
    prog, task = _progress(len(ns) * runs, "runtime")
    with prog:
        _guard(lambda: run_runtime(s, out, progress=lambda k: prog.advance(task, k)))
    md, _ = runtime_summary(out, ns, s.methods)
    typer.echo(f"\nRuntime (s per solve, single thread; time_s: fastest of {s.repeats} interleaved runs per "
               "topology, mean over topologies; median_s: median of all those runs)\n")
    typer.echo(md)


if __name__ == "__main__":
    app()
