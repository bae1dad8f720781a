"""Where one ``uavrel swarm up`` command's wall time goes: the launcher's stages, timed in its process.

Runs the CLI in this process (``python tools/timeline_swarm.py swarm up SCENARIO ...``, the same
arguments as ``python -m uavrel.cli``) with a timer around each stage of the launcher, and prints
them at the end, in start order, as seconds since this script started: the imports, measuring every
UAV, writing the run's inputs, the zygote, the scheduler's start (``wait_locators``), forking the
agents (and each ``os.fork`` of the launcher's heap), the run (``_monitor``: ready, phases, exit),
merging the traces, the centralized reference, the summary, the table. Why a wrapper rather than
timers in the launcher: the stages are those of the code as it stands, untouched, and the same
script times any checkout (``PYTHONPATH`` at it).

``--profile-uavs 1,46`` (before the CLI's arguments) also profiles those forked agents' main
threads by thread CPU time (cProfile) into ``--profile-dir`` (``uav-N.prof``; read them with
``python -m pstats``): where an agent's CPU goes per message and per phase.

    OPENBLAS_NUM_THREADS=1 python tools/timeline_swarm.py swarm up scenarios/paper-100.yaml -q --out DIR
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
import time
from pathlib import Path

T0 = time.time()
PID = os.getpid()
MARKS: list[tuple[str, float, float]] = []
FORKS: list[float] = []


def _mark(name: str, t0: float, t1: float) -> None:
    if os.getpid() == PID:          # a forked agent runs the wrapped code too: not its stages
        MARKS.append((name, t0 - T0, t1 - T0))


def _timed(obj: object, attr: str, name: str | None = None) -> None:
    """Replace ``obj.attr`` by the same callable with a timer around it."""
    f = getattr(obj, attr)

    @functools.wraps(f)
    def w(*a, **k):
        t = time.time()
        try:
            return f(*a, **k)
        finally:
            _mark(name or attr, t, time.time())

    setattr(obj, attr, w)


def _fork() -> int:
    t = time.perf_counter()
    pid = _os_fork()
    if pid:
        FORKS.append(time.perf_counter() - t)
    return pid


_os_fork = os.fork


def _profiled(zy, uavs: set[int], out: Path) -> None:
    """Forked agents of ``uavs`` run under cProfile (thread CPU time), dumped where they return."""
    agent = zy.Zygote.agent

    def profiled_agent(self, argv):
        run = agent(self, argv)
        uav = int(argv[argv.index("--uav") + 1])
        if uav not in uavs:
            return run

        def prun() -> int:
            import cProfile

            pr = cProfile.Profile(time.thread_time)
            pr.enable()
            try:
                return run()
            finally:
                pr.disable()
                out.mkdir(parents=True, exist_ok=True)
                pr.dump_stats(str(out / f"uav-{uav}.prof"))

        return prun

    zy.Zygote.agent = profiled_agent


def main() -> None:
    argv = sys.argv[1:]
    uavs: set[int] = set()
    out = Path("profiles")
    while argv and argv[0] in ("--profile-uavs", "--profile-dir"):
        opt, val, argv = argv[0], argv[1], argv[2:]
        if opt == "--profile-uavs":
            uavs = {int(x) for x in val.split(",") if x}
        else:
            out = Path(val)
    sys.argv = [sys.argv[0], *argv]
    t = time.time()
    app = importlib.import_module("uavrel.cli.app")
    common = importlib.import_module("uavrel.cli.common")
    output = importlib.import_module("uavrel.cli.output")
    swarm = importlib.import_module("uavrel.swarm")
    experiment = importlib.import_module("uavrel.experiment")
    rundir = importlib.import_module("uavrel.rundir")
    zy = importlib.import_module("uavrel.runtime.zygote")
    suite = importlib.import_module("uavrel.sensors.suite")
    _mark("imports", t, time.time())
    for obj, attr, name in [
        (common, "_load", None), (swarm, "run_swarm", None), (suite.SensorSuite, "all_measurements", None),
        (rundir, "write_inputs", None), (swarm, "wait_locators", None), (swarm, "_start_agents", None),
        (swarm, "_monitor", None), (swarm, "_summarise", None), (swarm, "merge_traces", None),
        (experiment.Experiment, "summarise", None), (rundir, "write_summary", None), (output, "print_summary", None),
    ]:
        if hasattr(obj, attr):
            _timed(obj, attr, name)
    central = experiment.Experiment.centralized

    def centralized(self):
        t = time.time()
        cached = self._central is not None
        try:
            return central(self)
        finally:
            if not cached:              # the first call computes it; the others read it
                _mark("centralized reference", t, time.time())

    experiment.Experiment.centralized = centralized
    prepare = zy.Zygote.prepare.__func__

    def timed_prepare(cls, *a, **k):
        t = time.time()
        try:
            return prepare(cls, *a, **k)
        finally:
            _mark("Zygote.prepare", t, time.time())

    zy.Zygote.prepare = classmethod(timed_prepare)
    os.fork = _fork
    if uavs:
        _profiled(zy, uavs, out)
    try:
        app.main()
    except SystemExit:
        pass        # the CLI's exit code: the timeline is printed all the same
    finally:
        if os.getpid() == PID:
            _mark("end", time.time(), time.time())
            if FORKS:
                fs = sorted(FORKS)
                print(f"os.fork in the launcher: {len(fs)}, median {fs[len(fs) // 2] * 1e3:.1f} ms, "
                      f"sum {sum(fs):.2f} s", file=sys.stderr)
            for n, a, b in sorted(MARKS, key=lambda m: m[1]):
                print(f"{n:<24} {a:7.2f} -> {b:7.2f} s  ({b - a:6.2f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
