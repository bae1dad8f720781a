"""`uavrel formation ...`: the 2018 paper's benchmarks (static, tracking, runtime).

Thin edge: parse options, build the typed settings, call the runners in
``uavrel.formation.bench`` with a rich progress bar, then print the summary tables that
``uavrel.formation.tables`` wrote into --out (markdown, CSV, PNG). Output folders are
resumable: rerunning with the same --out skips trials already on disk.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated, Optional

import typer

from uavrel.cli.common import FLAG, Command, Group

app = typer.Typer(help="Range-only formation tracking (Wang et al., JSAC 2018).",
                  no_args_is_help=True, cls=Group)
bench_app = typer.Typer(help="Reproduce section VII: static | tracking | runtime.",
                        no_args_is_help=True, cls=Group)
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


def _compact(md: str, keep: int) -> str:
    """The first ``keep`` columns of a markdown table plus its method columns, with short
    names, so the terminal table fits about 100 columns (the files keep every column)."""
    lines = [x for x in md.strip().splitlines() if x.startswith("|")]
    if not lines:
        return md
    rows = [[c.strip() for c in x.strip("|").split("|")] for x in lines]
    cols = [k for k, h in enumerate(rows[0]) if k < keep or h.endswith("_mean_err_m") or h.endswith("_err_m")]
    short = lambda h: h.replace("_mean_err_m", "").replace("_err_m", "").replace("_m", "")
    out = []
    for i, r in enumerate(rows):
        cells = [short(r[k]) if i == 0 else r[k] for k in cols]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def _wrote(out: Path, prefix: str) -> None:
    from uavrel.formation.tables import written_files

    files = written_files(out, prefix)
    typer.echo("wrote: " + ", ".join(str(p) for p in files))


@bench_app.command("static", cls=Command)
def static_cmd(
    out: OutOpt = Path("out/formation"),
    runs: Annotated[int, typer.Option("--runs", help="Random topologies per (R, sigma) (paper: 200).")] = 20,
    radii: Annotated[str, typer.Option(help="Ranging radii in metres.")] = "40,45,50,55,60,65,70,75",
    sigmas: Annotated[str, typer.Option(help="Range noise sigmas in metres.")] = "1,2,5",
    nodes: Annotated[int, typer.Option(help="Nodes per topology.")] = 50,
    methods: Annotated[str, typer.Option(help="Methods to run: wcs, arap, sdp, ekf as published; "
                                         "wcs+smacof, arap+smacof, sdp+smacof, iekf (ours, labelled); "
                                         "arap_mds (ARAP from WCS's MDS-MAP start, an ablation).")]
        = "wcs,arap,sdp,ekf,wcs+smacof,arap+smacof,sdp+smacof",
    seed: SeedOpt = 2018,
) -> None:
    """Fig. 7: 50 nodes in 300 x 100 x 100 m; mean error per R and CDFs at R = 40, 50."""
    _pin_threads()
    from uavrel.formation.bench import PAPER_BASELINES, STATIC_METHODS, StaticSettings, read_jsonl, run_static, _key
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
    first = md.split("\n\n")[0]
    typer.echo(f"\nStatic: mean node error (m) over the largest component after O(3) alignment "
               f"(full tables: {out}/static_mean_error*.md / .csv)\n")
    typer.echo(_compact(first, 5))
    recs = [r for R in s.radii_m for sg in s.sigmas_m
            for r in read_jsonl(out / "static" / f"{_key(R, sg)}.jsonl")]
    inacc = sum(r.get("sdp_status") == "optimal_inaccurate" for r in recs)
    if "sdp" in s.methods or "sdp+smacof" in s.methods:
        typer.echo(f"SDP: {inacc} of {len(recs)} solves reported optimal_inaccurate by the solver (kept).")
    focus = [c for c in checks if c["R"] in (40, 50)]
    if focus and "wcs" in s.methods:
        base = [m for m in PAPER_BASELINES if m in s.methods]
        ok = sum(c["wcs"] < min(c[m] for m in base) for c in focus)
        typer.echo(f"WCS below {'/'.join(base).upper()} at R in {{40, 50}}, all component nodes: "
                   f"{ok} of {len(focus)} settings")
        for tag, label in (("rigid", "largest rigid set"), ("rigid_sets", "every rigid set")):
            rig = [c for c in focus if tag in c]
            okr = sum(c[tag]["wcs"] < min(c[tag][m] for m in base) for c in rig)
            typer.echo(f"WCS below {'/'.join(base).upper()} at R in {{40, 50}}, localisable nodes "
                       f"({label}): {okr} of {len(rig)} settings")
    _wrote(out, "static")


@bench_app.command("tracking", cls=Command)
def tracking_cmd(
    out: OutOpt = Path("out/formation"),
    runs: Annotated[int, typer.Option("--runs", help="Runs per (R, sigma) (paper: 30).")] = 5,
    settings: Annotated[str, typer.Option(help="R:sigma pairs.")] = "55:1,55:5,45:1,45:5",
    regime: Annotated[str, typer.Option("--regime", help="Motion: expanding (the paper's swarm, "
                                        "scenarios/formation/jsac18-expanding.yaml), fast (jsac18-fast.yaml) "
                                        "or a regime file.")] = "expanding",
    slots: Annotated[Optional[int], typer.Option(help="Time slots per run (default: the regime's).")] = None,
    uavs: Annotated[Optional[int], typer.Option(help="UAVs (default: the regime's).")] = None,
    methods: Annotated[str, typer.Option(help="Methods: wckf, arap, ekf, sdp as published; wckf+refined, "
                                         "arap+smacof, ekf+smacof, sdp+smacof, iekf, wcs, wcs+smacof (ours, labelled).")]
        = "wckf,wckf+refined,arap,ekf,sdp,arap+smacof,ekf+smacof,sdp+smacof",
    controls: Annotated[bool, typer.Option("--controls/--no-controls", metavar=FLAG, help="Give the filters each UAV's "
                                           "acceleration (eq. 12's B u).")] = False,
    seed: SeedOpt = 2018,
) -> None:
    """Tables III-IV: 30 UAVs moving randomly (0-20 m/s) in a 100 m cube, 100 slots."""
    _pin_threads()
    from uavrel.formation.bench import TRACK_METHODS, TrackingSettings, run_tracking
    from uavrel.formation.regime import RegimeError, load_regime, regime_name
    from uavrel.formation.tables import tracking_summary
    _check_runs(runs)
    try:
        pairs = tuple((float(a), float(b)) for a, b in (p.split(":") for p in settings.split(",")))
    except ValueError:
        raise typer.BadParameter(f"--settings must look like 55:1,45:5, got {settings!r}")
    ms = _methods(methods, TRACK_METHODS)
    if "wckf" not in ms:
        raise typer.BadParameter("--methods must include wckf")
    try:
        motion = load_regime(regime)
    except RegimeError as exc:
        raise typer.BadParameter(str(exc))
    motion = replace(motion, slots=motion.slots if slots is None else slots, n=motion.n if uavs is None else uavs)
    if motion.slots < 2 or motion.n < 5:
        raise typer.BadParameter("--slots must be >= 2 and --uavs >= 5")
    s = TrackingSettings(settings=pairs, runs=runs, seed=seed, methods=ms, controls=controls, motion=motion)
    prog, task = _progress(len(pairs) * runs, "tracking")
    with prog:
        _guard(lambda: run_tracking(s, out, progress=lambda k: prog.advance(task, k)))
    md3, md4, _ = tracking_summary(out, pairs, ms)
    state = (f"regime {regime_name(motion)} (dt = {motion.dt_s:g} s), controls "
             f"{'on' if controls else 'off'}")
    typer.echo(f"\nTable III: average error over all slots (m), {state}; improvement = WCKF vs the best "
               "of ARAP/EKF/SDP as published; paper 21.6-35.9 % (printed; 37.6 % from its errors at R55 s5)\n")
    typer.echo(_compact(md3, 7))
    typer.echo(f"Table IV: slots 50-100 (m), {state}; paper 28-48 %\n")
    typer.echo(_compact(md4, 7))
    _wrote(out, "tracking")


@bench_app.command("runtime", cls=Command)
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
