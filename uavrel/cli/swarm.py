"""CLI commands of the real-process runtime: ``swarm up``, ``swarm router``, ``agent``, ``report``.

Mounted on the main app by :func:`register` (one line in :mod:`uavrel.cli.app`).
Exit codes (docs/RUNTIME.md "Verdict and exit codes"): 0 converged (a quorum of UAVs alive with an
estimate, every alive one stopped by the rule), 1 did not converge, 2 bad input (also a run
directory that is taken or not empty), 3 a runtime fault (a process failed or hung, the quorum
lost to crashed / dropped UAVs, too little free space, a write failed), 130 interrupted.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from uavrel.cli.common import FLAG, Command, FormatOpt, Group, ModelOpt, SeedOpt, SetOpt, scheme_opt

swarm_app = typer.Typer(cls=Group, no_args_is_help=True, help="Run the swarm as real processes over Zenoh.")


class _Progress:
    """Live status line from the scheduler's trace: phase, round, converged UAVs, virtual time."""

    def __init__(self, n: int, enabled: bool) -> None:
        self.n = n
        self.enabled = enabled
        self.live = None
        self.state = {"stage": "starting", "phase": 0, "kind": "", "round": 0, "stopped": 0, "alive": n,
                      "virtual_ms": 0.0}

    def __enter__(self) -> "_Progress":
        if self.enabled:
            from rich.live import Live

            self.live = Live(self._render(), refresh_per_second=5, transient=True)
            self.live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.live is not None:
            self.live.__exit__(None, None, None)

    def _render(self):
        from rich.text import Text

        s = self.state
        return Text(f"[{s['stage']}] phase {s['phase']} ({s['kind']})  round {s['round']}  "
                    f"converged {s['stopped']}/{s['alive']} UAVs  virtual {s['virtual_ms']:.1f} ms")

    def __call__(self, ev: dict) -> None:
        kind = ev.get("ev")
        if kind == "register":
            self.state["stage"] = "registering"
        elif kind == "all_ready":
            self.state["stage"] = "running"
        elif kind == "phase":
            self.state.update(phase=ev["phase"], kind=ev["kind"], round=ev["round"], stopped=ev["stopped"],
                              alive=ev["alive"], virtual_ms=ev["virtual_ms"])
        elif kind == "dead":
            self.state["stage"] = f"UAV {ev['uav']} {ev['cause']}"
        elif kind == "stop":
            self.state["stage"] = "stopping"
        if self.live is not None:
            self.live.update(self._render())


def _ids(spec: str | None, n: int) -> tuple[int, ...] | None:
    """``"1-5,8"`` -> (1, 2, 3, 4, 5, 8)."""
    from uavrel.cli.common import UserError

    if spec is None:
        return None
    out: list[int] = []
    try:
        for part in spec.split(","):
            a, _, b = part.partition("-")
            out += list(range(int(a), int(b or a) + 1))
    except ValueError:
        raise UserError(f"--local {spec!r}: expected ids like 1-5,8") from None
    if not out or min(out) < 1 or max(out) > n:
        raise UserError(f"--local {spec!r}: ids must be within 1..{n}")
    return tuple(sorted(set(out)))


def _claim_run_dir(out: Path | None, name: str) -> Path:
    """The run directory, claimed atomically (uavrel.rundir.claim_run_dir): ``--out``, or a new
    ``runs/<name>-<time>[-k]``. Taken or not empty: one line, exit 2."""
    from datetime import datetime

    from uavrel.cli.common import UserError
    from uavrel.rundir import RunDirError, claim_run_dir

    if out is not None:
        try:
            return claim_run_dir(out)
        except RunDirError as exc:
            raise UserError(str(exc)) from None
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    for k in range(1, 1000):
        cand = Path("runs") / (f"{name}-{stamp}" if k == 1 else f"{name}-{stamp}-{k}")
        if cand.exists():
            continue
        try:
            return claim_run_dir(cand)
        except RunDirError:
            continue          # another launcher took it between the check and the claim
    raise UserError(f"no free run directory name under runs/ for {name}-{stamp}")


@swarm_app.command("up", cls=Command)
def swarm_up(
    scenario: Annotated[Path, typer.Argument(metavar="SCENARIO", help="scenario YAML file")],
    scheme: Annotated[Optional[str], scheme_opt("sequential | parallel | ripple | dgs | asapp")] = None,
    model: ModelOpt = None,
    seed: SeedOpt = None,
    set_: SetOpt = None,
    out: Annotated[Optional[Path], typer.Option(metavar="DIR", help="run directory, new or empty",
                                                show_default="runs/<name>-swarm-<time>")] = None,
    timeout: Annotated[Optional[float], typer.Option(metavar="S", help="give up after this many seconds",
                                                     show_default="120 + 4 per UAV and period")] = None,
    phase_timeout: Annotated[float, typer.Option(metavar="S", help="a UAV silent this long in a phase is dropped (s)")] = 60.0,
    listen: Annotated[Optional[list[str]], typer.Option(metavar="ENDPOINT", help="extra scheduler listen endpoint for other hosts, e.g. tcp/10.0.0.1:7447 (repeatable)")] = None,
    local: Annotated[Optional[str], typer.Option(metavar="IDS", help="start only these UAV ids here (others join with `uavrel agent`), e.g. 1-5")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", metavar=FLAG, help="no live progress")] = False,
    lease_ms: Annotated[Optional[int], typer.Option(metavar="MS", help="Zenoh session lease (ms): a UAV frozen this long loses its token and is dropped",
                                                    show_default="Zenoh's, 10 s")] = None,
    no_memory_check: Annotated[bool, typer.Option("--no-memory-check", metavar=FLAG, help="start the swarm even if its memory estimate exceeds what this machine has available")] = False,
    fmt: FormatOpt = "table",
    spawn: Annotated[str, typer.Option(metavar="MODE", help="fork: agents forked from the launcher, sharing its imports and read-only data (uavrel/runtime/zygote.py); exec: one fresh interpreter per agent")] = "fork",
) -> None:
    """Start the scheduler and one process per UAV, wait, write summary.json, print the results."""
    from uavrel.cli.common import UserError, _load, check_format, scheme_overrides
    from uavrel.cli.output import print_summary
    from uavrel.runtime.memguard import MemoryGuardError, check_fits
    from uavrel.runtime.zygote import SPAWN_MODES
    from uavrel.swarm import SwarmOptions, run_swarm

    from uavrel.schemes import orders

    if scheme is not None and scheme not in orders.names():      # centralized has no swarm to run
        raise UserError(f"--scheme {scheme}: the swarm runs {', '.join(orders.names())} "
                        "(centralized: `uavrel sim --scheme centralized`)")
    check_format(fmt)
    s = _load(scenario, seed, set_, scheme_overrides(scheme, model))
    if s.estimation.scheme == "centralized":
        raise UserError("the swarm runs distributed schemes only (sequential, parallel, ripple); "
                        "use `uavrel sim --scheme centralized`")
    if spawn not in SPAWN_MODES:
        raise UserError(f"--spawn {spawn!r}: expected one of {', '.join(SPAWN_MODES)}")
    local_ids = _ids(local, s.n_uavs)
    if not no_memory_check:     # before the run directory or any process exists
        try:
            check_fits(s, len(local_ids) if local_ids is not None else s.n_uavs, spawn=spawn)
        except MemoryGuardError as exc:
            raise UserError(str(exc)) from None
    run = _claim_run_dir(out, f"{s.name}-swarm-{s.estimation.scheme}-{s.estimation.model}")
    opts = SwarmOptions(run_dir=run.resolve(), timeout_s=timeout, phase_timeout_s=phase_timeout,
                        sched_listen=("tcp/127.0.0.1:0", *(listen or [])), local_uavs=local_ids,
                        lease_ms=lease_ms, spawn=spawn)
    with _Progress(s.n_uavs, enabled=not quiet and sys.stderr.isatty()) as prog:
        code, summary, msg = run_swarm(s, opts, progress=prog)
    to_stderr = fmt != "table"          # stdout holds only the table
    if summary is not None:
        print_summary(summary, run, fmt)   # drops are rows of the table
        sw = summary["swarm"]
        dead = ", ".join(f"UAV {d}" if isinstance(d, int) else str(d) for d in sw["dead"]) or "none"
        typer.echo(f"processes: {s.n_uavs + 1} (scheduler and one per UAV), spawned by {sw['spawn']} in {sw['spawn_s']:.2f} s, "
                   f"dead: {dead}", err=to_stderr)
    if msg:
        typer.echo(msg, err=True)
    typer.echo(f"run directory: {run}", err=to_stderr)
    raise typer.Exit(code)


def _run_process(module: str, argv: list[str]) -> int:
    """Run a swarm process's entry point (``python -m agents.router`` / ``agents.uav``) in the
    foreground, the same program the launcher spawns; its exit code."""
    import subprocess

    return subprocess.call([sys.executable, "-m", module, *argv])


@swarm_app.command("router", cls=Command)
def swarm_router(
    connect: Annotated[list[str], typer.Option(metavar="ENDPOINT", help="the scheduler's router endpoint, e.g. tcp/10.0.0.1:7447")],
    listen: Annotated[Optional[list[str]], typer.Option(metavar="ENDPOINT", help="where this host's agents connect (repeatable)",
                                                        show_default="tcp/127.0.0.1:0")] = None,
    credentials: Annotated[Path, typer.Option(metavar="FILE", help="the run's auth/router.json (copy RUN/auth/ from the first host)")] = ...,
    locator_file: Annotated[Optional[Path], typer.Option(metavar="FILE", help="write the real locators here")] = None,
    lease_ms: Annotated[Optional[int], typer.Option(metavar="MS", help="Zenoh link lease (ms): the run's --lease-ms, so the scheduler notices a lost host as fast as a lost UAV")] = None,
) -> None:
    """A router for a second host: links to the scheduler's router, serves local agents."""
    argv = [a for c in connect for a in ("--connect", c)] + [a for li in (listen or []) for a in ("--listen", li)]
    argv += ["--credentials", str(credentials)]
    if locator_file is not None:
        argv += ["--locator-file", str(locator_file)]
    if lease_ms is not None:
        argv += ["--lease-ms", str(lease_ms)]
    raise typer.Exit(_run_process("agents.router", argv + ["--no-parent-watch"]))


def agent(
    run_id: Annotated[str, typer.Option(metavar="RUN_ID", help="the run id (printed in RUN_DIR/processes.json / sched.json)")],
    uav: Annotated[int, typer.Option(metavar="ID", help="this UAV's id (1..N)")],
    connect: Annotated[list[str], typer.Option(metavar="ENDPOINT", help="Zenoh endpoint of a router of the run (repeatable)")],
    run_dir: Annotated[Path, typer.Option(metavar="DIR", help="where this agent's trace/ and logs/ go")] = Path("."),
    credentials: Annotated[Optional[Path], typer.Option(metavar="FILE", help="this UAV's credentials",
                                                        show_default="RUN_DIR/auth/uav-NNN.json")] = None,
) -> None:
    """Start one UAV by hand against a run (e.g. on another host)."""
    argv = ["--run-id", run_id, "--uav", str(uav), "--run-dir", str(run_dir), "--no-parent-watch"]
    if credentials is not None:
        argv += ["--credentials", str(credentials)]
    for c in connect:
        argv += ["--connect", c]
    raise typer.Exit(_run_process("agents.uav", argv))


def report(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN_DIR", help="a run directory of `uavrel sim` (also --compare) "
                                                                    "or `uavrel swarm up`, also an interrupted one")],
    no_plots: Annotated[bool, typer.Option("--no-plots", metavar=FLAG, help="tables only")] = False,
    fmt: FormatOpt = "table",
) -> None:
    """Tables and PNG plots of a run: accuracy, packets, bytes, latency, drops, convergence.

    The plots go to RUN_DIR/report/. An interrupted swarm's directory (no summary.json) gets what
    its trace holds, marked partial. Terms: docs/GLOSSARY.md."""
    from uavrel.cli.common import UserError, check_format
    from uavrel.cli.output import print_tables
    from uavrel.report import ReportError, make_report

    check_format(fmt)
    try:
        rep = make_report(run_dir, plots=not no_plots)
    except ReportError as exc:
        raise UserError(str(exc)) from None
    print_tables(rep.tables, fmt)
    for p in rep.plots:
        typer.echo(f"plot: {p}", err=fmt != "table")


def register(app: typer.Typer) -> None:
    """Mount these commands on the main ``uavrel`` app."""
    app.add_typer(swarm_app, name="swarm")
    app.command("agent", cls=Command)(agent)
    app.command("report", cls=Command)(report)
