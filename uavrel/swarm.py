"""The swarm launcher behind ``uavrel swarm up``: describe the processes, run them, summarise.

Order of events (docs/RUNTIME.md):

1. the scenario is already validated by the caller; the run directory gets the run's
   credentials;
2. the scheduler starts first (a Zenoh router on ``tcp/127.0.0.1:0``), and while its interpreter
   imports on the other core the launcher measures every UAV and writes ``scenario.yaml``,
   ``truth.json`` and ``measurements.json`` (as the reference executor writes them); the
   scheduler waits for ``scenario.yaml``, and its real locator is read back from ``sched.json``,
   which it writes once it listens;
3. the N agents start as clients of that locator, each in its own process group: exec'd
   (``--spawn exec``, one ``python -m agents.uav`` each) or forked from the launcher
   (``--spawn fork``, the default: :mod:`uavrel.runtime.zygote`), each with its own session;
4. the launcher shows live progress from the scheduler's trace, watches the children and
   an overall deadline, and stops everything (SIGINT -> SIGTERM -> SIGKILL, within 5 s)
   on Ctrl-C, on a failure or on a hang;
5. the traces are merged into ``summary.json`` by the same summary code as ``uavrel sim``, next
   to the centralized reference solution, which a launcher thread computed while the swarm ran
   (:class:`_Reference`).

Two swarms at once on one host do not interfere: each has its own run id (the key
space prefix) and its own router port.
"""

from __future__ import annotations

import faulthandler
import gc
import json
import logging
import os
import secrets
import shutil
import signal
import sys
import threading
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from uavrel.runtime.lifecycle import EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, EXIT_OK
from uavrel.runtime.procs import Child, ProcSpec, Supervisor
from uavrel.runtime.zygote import Zygote
from uavrel.clock import sleep_s, wall_time_ns, wall_time_s
from uavrel.blas import blas_env
from uavrel.net import auth
from uavrel.net.zenoh_bus import SMALL_RUNTIME
from uavrel.scenario import Scenario
import numpy as np

from uavrel.runtime.record import RunRecord, run_record
from uavrel.names import LOCATOR_FILE, SCHEDULER, TRACKER, log_path, out_path, proc_name, trace_path, uav_of
from uavrel.trace import atomic_write_text, read_trace

log = logging.getLogger(__name__)


class SwarmError(RuntimeError):
    """The swarm could not run to the end; one line for the user, with the exit code."""

    def __init__(self, msg: str, code: int = EXIT_FAILURE) -> None:
        super().__init__(msg)
        self.code = code


@dataclass(frozen=True)
class SwarmOptions:
    run_dir: Path
    run_id: str | None = None
    timeout_s: float | None = None              # whole run; default from the swarm size
    phase_timeout_s: float = 60.0
    register_timeout_s: float | None = None
    lease_ms: int | None = None
    sched_listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    local_uavs: tuple[int, ...] | None = None   # None: start every UAV here
    python: str = sys.executable
    stop_total_s: float = 4.5
    compare_reference: bool = True              # centralized + observability for the summary
    extra_env: dict[str, str] = field(default_factory=dict)
    spawn: str = "fork"                         # "exec" | "fork" (uavrel.runtime.zygote)


def new_run_id(name: str) -> str:
    safe = "".join(c if c.isalnum() or c in "_-" else "-" for c in name)[:32] or "run"
    return f"{safe}-{os.getpid()}-{secrets.token_hex(3)}"


def child_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    env = {**blas_env(), "PYTHONUNBUFFERED": "1", "ZENOH_RUNTIME": SMALL_RUNTIME}
    env.update(extra or {})
    return env


def scheduler_spec(o: SwarmOptions, run_id: str, n: int, wait_scenario_s: float = 0.0) -> ProcSpec:
    """``wait_scenario_s``: how long the scheduler waits for the run's scenario.yaml to appear (it
    is started before the launcher has measured every UAV and written it)."""
    argv = [o.python, "-m", "agents.scheduler", "--run-dir", str(o.run_dir), "--run-id", run_id,
            "--credentials", str(o.run_dir / auth.AUTH_DIR / auth.cred_name(auth.SCHED_USER)),
            "--phase-timeout", str(o.phase_timeout_s),
            "--register-timeout", str(o.register_timeout_s or 60.0 + 1.0 * n),
            "--wait-scenario", str(wait_scenario_s)]
    for ep in o.sched_listen:
        argv += ["--listen", ep]
    if o.lease_ms:
        argv += ["--lease-ms", str(o.lease_ms)]
    env = child_env(o.extra_env)
    env.pop("ZENOH_RUNTIME")      # the router keeps Zenoh's default pools
    return ProcSpec(SCHEDULER, tuple(argv), env, out_path(o.run_dir, SCHEDULER))


def agent_spec(o: SwarmOptions, run_id: str, uav: int, locators: list[str]) -> ProcSpec:
    argv = [o.python, "-m", "agents.uav", "--run-id", run_id, "--uav", str(uav), "--run-dir", str(o.run_dir),
            "--credentials", str(o.run_dir / auth.AUTH_DIR / auth.cred_name(uav))]
    for loc in locators:
        argv += ["--connect", loc]
    if o.lease_ms:
        argv += ["--lease-ms", str(o.lease_ms)]
    return ProcSpec(proc_name(uav), tuple(argv), child_env(o.extra_env), out_path(o.run_dir, uav))


def tracker_spec(o: SwarmOptions, run_id: str, locators: list[str], scenario: Scenario) -> ProcSpec:
    """The read-only WCKF tracker (agents/tracker.py), fed by the UWB ranges of the Init_cmds."""
    argv = [o.python, "-m", "agents.tracker", "--run-id", run_id, "--run-dir", str(o.run_dir),
            "--credentials", str(o.run_dir / auth.AUTH_DIR / auth.cred_name(auth.TRACKER_USER)),
            "--range-sigma", str(scenario.sensors.uwb.sigma_m), "--sigma-a", str(scenario.tracker.sigma_a_mps2)]
    for loc in locators:
        argv += ["--connect", loc]
    return ProcSpec(TRACKER, tuple(argv), child_env(o.extra_env), out_path(o.run_dir, TRACKER))


def tracker_summary(run_dir: Path, truth: dict) -> dict | None:
    """The tracker's last formation estimate against the truth (best O(3) alignment, as the 2018 paper)."""
    from uavrel.formation.align import node_errors

    p = trace_path(run_dir, TRACKER)
    if not p.exists():
        return None
    forms = [e for e in read_trace(p) if e.get("ev") == "formation"]
    if not forms:
        return {"steps": 0}
    last = forms[-1]
    ids = sorted(int(k) for k in last["positions"] if int(k) in truth)
    if len(ids) < 4:
        return {"steps": len(forms), "n_uavs": len(ids)}
    est = np.array([last["positions"][str(i)] for i in ids])
    tru = np.array([truth[i].t for i in ids])
    err = node_errors(est, tru)
    return {"steps": len(forms), "n_uavs": len(ids), "mean_error_m": float(err.mean()),
            "rmse_m": float(np.sqrt(np.mean(err**2))), "phase": last["phase"]}


def loopback_locators(locators: list[str]) -> list[str]:
    """Agents on this host connect over loopback (DESIGN.md: explicit 127.0.0.1 endpoints)."""
    lo = [x for x in locators if "127.0.0.1" in x]
    return lo or list(locators)


def wait_locators(path: Path, sched: Child, timeout_s: float = 30.0) -> list[str]:
    deadline = wall_time_s() + timeout_s
    while wall_time_s() < deadline:
        if path.exists():
            try:
                return list(json.loads(path.read_text())["locators"])
            except (ValueError, KeyError):
                pass        # caught mid-write: read it again on the next poll
        if sched.poll() is not None:
            raise SwarmError(f"the scheduler exited with code {sched.poll()} before listening; "
                             f"see {log_path(path.parent, 'scheduler')}")
        sleep_s(0.02)
    raise SwarmError(f"the scheduler did not listen within {timeout_s:.0f} s")


class _Tail:
    """Reads new complete lines of a growing trace file."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.pos = 0

    def new(self) -> list[dict]:
        if not self.path.exists():
            return []
        with open(self.path, "rb") as f:
            f.seek(self.pos)
            data = f.read()
        cut = data.rfind(b"\n") + 1
        self.pos += cut
        out = []
        for raw in data[:cut].splitlines():
            try:
                out.append(json.loads(raw))
            except ValueError:
                continue
        return out


ProgressFn = Callable[[dict], None]


class _Interrupt(Exception):
    """SIGINT / SIGTERM turned into an exception, so the launcher's cleanup runs."""


class _Signals:
    """SIGINT / SIGTERM -> :class:`_Interrupt`, raised once, and never between starting a child and
    recording it: inside :meth:`held` the signal is only noted and raised on leaving. (Raised inside
    ``Popen``, which waits for the child's exec, it lost a child already running: Ctrl-C during
    the spawn left one UAV behind.)"""

    def __init__(self) -> None:
        self.hold = 0
        self.pending: str | None = None
        self.raised = False

    def handler(self, signum: int, _frame: object) -> None:
        if self.raised:
            return                      # the stop is under way
        name = signal.Signals(signum).name
        if self.hold:
            self.pending = self.pending or name
            return
        self.raised = True
        raise _Interrupt(name)

    @contextmanager
    def held(self):
        self.hold += 1
        try:
            yield
        finally:
            self.hold -= 1
            if not self.hold and self.pending and not self.raised:
                self.raised = True
                raise _Interrupt(self.pending)


def _disk_note(run_dir: Path) -> str:
    """" (no space left ...)" when the run directory's file system is (nearly) full."""
    try:
        free = shutil.disk_usage(run_dir).free
    except OSError:
        return ""
    return f" (no space left on the file system of {run_dir}: {free // 1024} kB free)" if free < 2**20 else ""


def run_swarm(scenario: Scenario, o: SwarmOptions, progress: ProgressFn | None = None) -> tuple[int, dict | None, str]:
    """Run one swarm to the end. Returns (exit code, summary or None, message)."""
    from uavrel.experiment import Experiment
    from uavrel.rundir import RunDirError, check_free_space

    run_id = o.run_id or new_run_id(scenario.name)
    exp = Experiment(scenario)
    try:
        check_free_space(o.run_dir, scenario.n_uavs)
        # fresh credentials for every principal, owner-only, before any child exists (net/auth.py)
        auth.generate(o.run_dir, run_id, scenario.n_uavs)
    except (auth.AuthError, RunDirError) as exc:
        return EXIT_FAILURE, None, f"error: {exc}"
    except OSError as exc:
        return EXIT_FAILURE, None, f"error: cannot write the run directory {o.run_dir}: {exc.strerror or exc}"
    ids = list(o.local_uavs) if o.local_uavs is not None else list(range(1, scenario.n_uavs + 1))
    timeout_s = o.timeout_s or (120.0 + 4.0 * scenario.n_uavs * scenario.motion.periods)   # 4 s per UAV and period
    # `kill -USR1 <launcher pid>` prints every thread's stack to stderr: for a launcher that
    # seems not to react (tests/test_swarm_faults.py asks for it when a stop times out).
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    # SIGINT and SIGTERM stop the swarm. SIGINT explicitly too: Python installs its
    # KeyboardInterrupt handler only where SIGINT was not ignored at start, and a non-interactive
    # shell ignores it in every `&` job (and so in all they start). The children run in their own
    # sessions, so the launcher is the only one that can stop them: with SIGINT ignored, `kill
    # -INT` left the swarm running (tests/test_swarm_faults.py). Both are restored on return
    # (None: a handler from outside Python, so the default goes back).
    entry_int, old_term = (signal.getsignal(x) or signal.SIG_DFL for x in (signal.SIGINT, signal.SIGTERM))
    t0 = wall_time_s()
    code, msg = EXIT_OK, ""
    sup = Supervisor()
    sigs = _Signals()
    spawn_s, spawn_ns = 0.0, 0
    reference: _Reference | None = None
    try:
        try:
            signal.signal(signal.SIGINT, sigs.handler)
            signal.signal(signal.SIGTERM, sigs.handler)
            # the scheduler first: its interpreter's imports run on the other core while this one
            # measures every UAV (single-threaded); it waits for scenario.yaml, written below
            with sigs.held():
                sched = sup.start(scheduler_spec(o, run_id, scenario.n_uavs, wait_scenario_s=timeout_s))
            _write_inputs(exp, scenario, o.run_dir)
            t0 = wall_time_s()
            # the zygote: the agent's modules imported, its read-only data built, before any child exists
            zygote = Zygote.prepare(o.run_dir, scenario, exp.suite) if o.spawn == "fork" and ids else None
            locs = wait_locators(o.run_dir / LOCATOR_FILE, sched)
            spawn_t0, spawn_ns = wall_time_s(), wall_time_ns()
            agents = _start_agents(sup, sigs, zygote, [agent_spec(o, run_id, i, loopback_locators(locs))
                                                       for i in ids])
            if scenario.tracker.enabled:
                with sigs.held():
                    sup.start(tracker_spec(o, run_id, loopback_locators(locs), scenario))
            spawn_s = wall_time_s() - spawn_t0
            if o.compare_reference:
                reference = _Reference(exp)     # after the last fork: a fork never copies its thread
                reference.start()
            _monitor(sup, sched, agents, o.run_dir, t0 + timeout_s, progress)
            sup.wait(agents, 10.0)
        except (KeyboardInterrupt, _Interrupt):
            code, msg = EXIT_INTERRUPTED, "interrupted"
        except SwarmError as exc:
            code, msg = exc.code, str(exc)
        except OSError as exc:          # a child's log file or the spawn itself (ENOSPC, EMFILE)
            code, msg = EXIT_FAILURE, f"cannot start the swarm: {exc.strerror or exc}{_disk_note(o.run_dir)}"
    finally:
        # a second Ctrl-C must not cut the stop short and leave orphans
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        try:
            rcs = sup.stop_all(o.stop_total_s)
        finally:
            signal.signal(signal.SIGINT, entry_int)
            signal.signal(signal.SIGTERM, old_term)
    wall_s = wall_time_s() - t0
    left = [c.spec.name for c in sup.children if c.poll() is None]
    if left:        # say so rather than claim a clean stop (pids in processes.json)
        code = code if code != EXIT_OK else EXIT_FAILURE
        stopped = f"{len(left)} child process(es) still running after the stop: {', '.join(left[:10])}"
    else:
        stopped = "every child process stopped" if code == EXIT_INTERRUPTED else ""
    msg = (": " if code == EXIT_INTERRUPTED else "; ").join(m for m in (msg, stopped) if m)
    try:
        atomic_write_text(o.run_dir / "processes.json", json.dumps(
            {"run_id": run_id, "returncodes": rcs, "pids": {c.spec.name: c.pid for c in sup.children},
             "stopped_by_launcher": {c.spec.name: c.stop_signal for c in sup.children if c.stop_signal}}, indent=1))
    except OSError as exc:
        return EXIT_FAILURE, None, (msg + "; " if msg else "") + \
            f"cannot write {o.run_dir / 'processes.json'}: {exc.strerror or exc}"
    if code != EXIT_OK:
        return code, None, msg
    if reference is not None:
        reference.join()        # _summarise reads its result (or, had it failed, computes it again)
    try:
        alive_at_end = {u for c in sup.children if c.stop_signal and (u := uav_of(c.spec.name)) is not None}
        return _summarise(exp, scenario, o, wall_s=wall_s, spawn_s=spawn_s, spawn_ns=spawn_ns, run_id=run_id, rcs=rcs,
                          alive_at_end=alive_at_end)
    except OSError as exc:
        return EXIT_FAILURE, None, f"cannot write the summary to {o.run_dir}: {exc.strerror or exc}"


class _Reference(threading.Thread):
    """The centralized reference solution the summary compares the swarm with
    (``Experiment.centralized``, the same computation ``uavrel sim`` makes), computed in the
    launcher while the swarm runs rather than after it: the phases leave a core idle much of the
    time (the TDMA slots are a chain of wake-ups across processes), and the launcher itself only
    watches. It starts after the last agent is forked (a forked child gets only the forking thread,
    and any lock this one held would stay locked in it) and freezes the launcher's heap first
    (``gc.freeze``): a full collection would otherwise write to every object's header and copy the
    pages the agents share with the launcher. A failure is not kept: the summary then computes the
    reference again in the main thread, where it raises as it always did."""

    def __init__(self, exp) -> None:
        super().__init__(name="centralized-reference", daemon=True)   # an interrupted run does not wait
        self.exp = exp

    def run(self) -> None:
        gc.freeze()
        try:
            self.exp.centralized()
        except Exception:   # noqa: BLE001  (computed again, and raised, by the summary: see above)
            log.debug("the centralized reference failed in the background", exc_info=True)


def _write_inputs(exp, scenario: Scenario, run_dir: Path) -> None:
    """Measure every UAV and write scenario.yaml, truth.json and measurements.json (as ``uavrel
    sim`` does); a failure to write them is a :class:`SwarmError` (one line)."""
    from uavrel.rundir import RunDirError, write_inputs

    ms, _ = exp.suite.all_measurements(0)
    try:
        write_inputs(run_dir, scenario, exp.truth_periods(), ms, exp.suite.camera)
    except RunDirError as exc:
        raise SwarmError(f"error: {exc}") from None
    except OSError as exc:
        raise SwarmError(f"error: cannot write the run directory {run_dir}: {exc.strerror or exc}") from None


def _summarise(exp, scenario: Scenario, o: SwarmOptions, *, wall_s: float, spawn_s: float, spawn_ns: int, run_id: str,
               rcs: dict[str, int | None], alive_at_end: set[int]) -> tuple[int, dict | None, str]:
    """summary.json from the merged traces, and the exit code of the verdict."""
    from uavrel.experiment import Config
    from uavrel.rundir import write_summary

    rec, extra = merge_traces(o.run_dir, scenario, wall_s, alive_at_end)
    cfg = Config(scenario.estimation.scheme, scenario.estimation.model)
    central = exp.centralized().states if o.compare_reference else None
    summary = exp.summarise(cfg, rec, central, executor="swarm")
    # spawn_started_ns: the wall clock of the traces' w_ns when the first agent was started
    summary["swarm"] = {**extra, "spawn_s": spawn_s, "spawn": o.spawn, "spawn_started_ns": spawn_ns,
                        "run_id": run_id, "returncodes": rcs}
    if scenario.tracker.enabled:
        summary["tracker"] = tracker_summary(o.run_dir, exp.truth)
    write_summary(o.run_dir, summary)
    bad = {k: v for k, v in rcs.items() if v not in (0, None) and k.startswith("uav") and
           k not in {proc_name(u) for u in extra["dead"]}}
    if bad:
        return EXIT_FAILURE, summary, f"processes failed: {bad}"
    if not summary["converged"]:
        # lost to crashed / dropped processes: a runtime fault (3); else the estimator's verdict (1)
        lost = summary.get("crashed", []) + summary.get("dropped", [])
        fault = lost and not summary.get("quorum", {}).get("met", True)
        return (EXIT_FAILURE if fault else EXIT_NOT_CONVERGED), summary, rec.verdict or "did not converge"
    return EXIT_OK, summary, ""


def _start_agents(sup: Supervisor, sigs: _Signals, zygote: Zygote | None, specs: list[ProcSpec]) -> list[Child]:
    """Every agent of this host: exec'd, or (``zygote``) forked with the heap frozen."""
    agents: list[Child] = []
    if zygote is None:
        for spec in specs:
            with sigs.held():       # a child is recorded before a Ctrl-C can unwind the spawn
                agents.append(sup.start(spec))
        return agents
    with zygote.frozen():
        for spec in specs:
            with sigs.held():
                agents.append(sup.start(spec, fork=zygote.agent(list(spec.argv[3:]))))   # after `python -m agents.uav`
    return agents


def _monitor(sup: Supervisor, sched: Child, agents: list[Child], run_dir: Path, deadline_s: float,
             progress: ProgressFn | None) -> None:
    tail = _Tail(trace_path(run_dir, SCHEDULER))
    started = False
    while True:
        for ev in tail.new():
            if ev.get("ev") == "all_ready":
                started = True
            if progress is not None:
                progress(ev)
        rc = sched.poll()
        if rc is not None:
            for ev in tail.new():
                if progress is not None:
                    progress(ev)
            if rc != 0:
                raise SwarmError(f"the scheduler exited with code {rc}: {_last_error(run_dir)}{_disk_note(run_dir)}")
            return
        if not started:
            for c in agents:
                if c.poll() not in (None, 0):
                    raise SwarmError(f"{c.spec.name} exited with code {c.poll()} before the run started; "
                                     f"see {c.spec.log_path}{_disk_note(run_dir)}")
        if wall_time_s() > deadline_s:
            hung = [c.spec.name for c in sup.running()]
            raise SwarmError(f"the run did not finish in time; still running: {', '.join(hung[:10])}")
        sleep_s(0.1)


def _last_error(run_dir: Path) -> str:
    p = trace_path(run_dir, SCHEDULER)
    if p.exists():
        errs = [e for e in read_trace(p) if e.get("ev") == "sched_error"]
        if errs:
            return errs[-1]["error"]
    return f"see {log_path(run_dir, 'scheduler')}"


def merge_traces(run_dir: Path, scenario: Scenario, wall_s: float,
                 alive_at_end: set[int] | frozenset[int] = frozenset()) -> tuple[RunRecord, dict]:
    """The per-process trace files as the run record (:func:`uavrel.runtime.record.run_record`,
    the same function ``uavrel sim`` uses on its in-memory traces)."""
    sched = list(read_trace(trace_path(run_dir, SCHEDULER)))
    uavs = {i: _TraceFile(trace_path(run_dir, i)) for i in range(1, scenario.n_uavs + 1)}
    return run_record(scenario, sched, uavs, wall_s, alive_at_end)


class _TraceFile:
    """One agent's trace file, decoded each time it is iterated: run_record reads one UAV's
    records at a time, so the launcher never holds every agent's records decoded at once (at 500
    UAVs they are 233 MB of JSONL, gigabytes as dicts). A missing file has no records."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __iter__(self):
        return iter(read_trace(self.path)) if self.path.exists() else iter(())
