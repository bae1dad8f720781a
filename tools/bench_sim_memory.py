"""Peak memory of one ``uavrel sim`` scheme run, for source trees side by side.

Each run is a fresh subprocess (``PYTHONPATH`` = the tree) that does what ``uavrel sim`` does:
builds the scenario's sensors (and the centralized baseline), runs the scheme in the in-process
executor, builds its run record and summary and writes its run directory (into a temporary
folder). It prints the peak resident set (``VmHWM`` of /proc/self/status) after the sensors,
after the iterations, after the run record and at the end (summary and run directory written),
the resident set (``VmRSS``) after LTI and after the iterations (what the iterations' records
added: the peak alone can hide it under the centralized solve's), the number of trace records
and their bytes in the run directory, the wall time from the executor's start to the written run
directory, and digests of summary.json and of every trace record, each without the fields that
differ from run to run (``w_ns``, ``pid`` and those named for wall or CPU time or a resident
set): equal digests, equal outputs. The trees run interleaved (tree A, tree B, tree A, ...) so
machine load hits both alike.

    python tools/bench_sim_memory.py --trees /work/main . --scenario scenarios/paper-20.yaml --scheme dgs

``--replay TRACE.jsonl`` instead replays the records of a trace file (a real run's, e.g. one UAV's
``trace/uav-005.jsonl``) through ``write`` into a list of dicts, into a
:class:`~uavrel.runtime.tracing.MemoryTrace` (their JSONL text in memory) and into a
:class:`~uavrel.runtime.tracing.SpooledTrace` (``uavrel sim``'s: spooled to a file), and prints
the bytes each holds in memory (tracemalloc), per record and in total.

``--merge RUN_DIR`` builds the run record of a kept ``uavrel swarm up`` run directory from its
trace files (``uavrel.swarm.merge_traces``, what the launcher does after its agents exit) under
each tree in a fresh subprocess, and prints the peak resident set, the records the run record
keeps, the drops by cause and the states (which must agree between the trees):

    python tools/bench_sim_memory.py --trees /tmp/old . --merge /tmp/keep/synthetic-500-swarm-fork
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

#: What both children start with: the tree's own uavrel (checked), one BLAS thread, and the
#: process's memory figures from /proc/self/status.
PRELUDE = r"""
import json, sys, time
from pathlib import Path
import uavrel
assert Path(uavrel.__file__).resolve().is_relative_to(Path.cwd().resolve()), uavrel.__file__
from uavrel.blas import pin_blas_threads
pin_blas_threads(force=True)

def status_mb(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) / 1024
    return float("nan")   # no /proc (not Linux): the figure is missing, not wrong

def hwm_mb():
    return status_mb("VmHWM")
"""

CHILD = PRELUDE + r"""
import hashlib, tempfile
from uavrel.scenario import load_scenario
from uavrel.experiment import Config, Experiment
from uavrel.sim import InProcessExecutor
from uavrel.trace import read_trace

def measured(k):
    # fields that differ from run to run of one tree (wall clock, process id, measured CPU time and memory)
    return k in ("w_ns", "pid") or "wall" in k or "cpu" in k or "rss" in k

def strip(o):
    if isinstance(o, dict):
        return {k: strip(v) for k, v in o.items() if not measured(k)}
    if isinstance(o, list):
        return [strip(v) for v in o]
    return o

def digest(recs):
    h = hashlib.sha256()
    for r in recs:
        h.update(json.dumps(strip(r), sort_keys=True).encode())
    return h.hexdigest()[:12]

scenario, scheme, seed, over = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
s = load_scenario(Path(scenario), [f"seed={seed}", *over])
exp = Experiment(s)
exp.centralized()
out = {"after_sensors_mb": hwm_mb()}
t0 = time.perf_counter()
ex = InProcessExecutor(exp.s, exp.suite, scheme=scheme, model="pbm")
ex.run_lti()
out["rss_after_lti_mb"] = status_mb("VmRSS")
ph = ex.pending
while ph is not None:
    ex.step(ph)
    ph = ex.planner.next_phase()
out["after_iterations_mb"] = hwm_mb()
out["rss_after_iterations_mb"] = status_mb("VmRSS")
out["records"] = sum(t.count if hasattr(t, "count") else len(t.records)   # a tree whose traces hold dicts
                     for t in [ex.sched_trace, *ex.traces.values()])
rec = ex.finish()
out["after_record_mb"] = hwm_mb()
# what ``uavrel sim`` does next: the summary, then the run directory (traces, summary.json)
summ = exp.summarise(Config(scheme, "pbm"), rec, exp.centralized().states)
with tempfile.TemporaryDirectory() as d:
    exp.write(Path(d), rec, summ)
    out["peak_mb"] = hwm_mb()
    out["wall_s"] = time.perf_counter() - t0
    out["summary"] = digest([json.loads(Path(d, "summary.json").read_text())])
    out["traces"] = digest(r for p in sorted(Path(d, "trace").glob("*.jsonl")) for r in read_trace(p))
    out["trace_mb"] = sum(p.stat().st_size for p in Path(d, "trace").glob("*.jsonl")) / 1e6
out["virtual_ms"] = rec.virtual_ms
print(json.dumps(out))
"""


def run(tree: Path, scenario: str, scheme: str, seed: int, over: list[str]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    # run in the tree: ``python -c`` puts the working directory first on sys.path, ahead of PYTHONPATH
    p = subprocess.run([sys.executable, "-c", CHILD, str(Path(scenario).resolve()), scheme, str(seed), *over],
                       env=env, cwd=tree, capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


MERGE_CHILD = PRELUDE + r"""
from uavrel.scenario import load_scenario
from uavrel.summary import drops_by_cause
from uavrel.swarm import merge_traces
run = Path(sys.argv[1])
t0 = time.perf_counter()
rec, _ = merge_traces(run, load_scenario(run / "scenario.yaml"), 0.0)
print(json.dumps({"peak_mb": hwm_mb(), "records": len(rec.events), "drops": drops_by_cause(rec.events),
                  "states": len(rec.states), "wall_s": time.perf_counter() - t0}))
"""


def merge(tree: Path, run_dir: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    p = subprocess.run([sys.executable, "-c", MERGE_CHILD, str(run_dir.resolve())],
                       env=env, cwd=tree, capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def replay(path: Path) -> None:
    import tracemalloc

    from uavrel.runtime.tracing import MemoryTrace, SpoolDir, SpooledTrace
    from uavrel.trace import read_trace

    recs = list(read_trace(path))
    print(f"{path}: {len(recs)} records")
    spool = SpoolDir()
    for label in ("list of dicts", "MemoryTrace", "SpooledTrace"):
        tracemalloc.start()
        base = tracemalloc.get_traced_memory()[0]
        if label != "list of dicts":
            held = (MemoryTrace(lambda: 0) if label == "MemoryTrace"
                    else SpooledTrace(lambda: 0, spool.path / "replay.jsonl", spool))
            for r in recs:
                held.write(r["ev"], **{k: v for k, v in r.items() if k not in ("ev", "w_ns")})
        else:
            held = []
            for r in recs:      # a new dict per record, as ``write`` built them
                held.append({"ev": r["ev"], "w_ns": int(r.get("w_ns", 0)),
                             **{k: v for k, v in r.items() if k not in ("ev", "w_ns")}})
        used = tracemalloc.get_traced_memory()[0] - base
        tracemalloc.stop()
        print(f"  {label:14} {used / 1e6:9.1f} MB  {used / len(recs):7.0f} B per record", flush=True)
        del held
    spool.cleanup()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", nargs="+", type=Path, default=[Path(".")])
    ap.add_argument("--scenario", default="scenarios/paper-20.yaml")
    ap.add_argument("--scheme", default="dgs")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--set", nargs="*", default=[], help="scenario overrides, key=value")
    ap.add_argument("--replay", type=Path, help="a trace file to replay instead of running a scenario")
    ap.add_argument("--merge", type=Path, help="a kept swarm run directory whose run record to build instead")
    a = ap.parse_args()
    if a.merge:
        print(f"{a.merge}: the swarm's run record from its trace files")
        print(f"{'tree':30} {'peak MB':>8} {'records kept':>13} {'states':>7} {'wall s':>7}  drops")
        for _ in range(a.repeat):
            for tree in a.trees:
                r = merge(tree.resolve(), a.merge)
                print(f"{str(tree):30} {r['peak_mb']:>8.0f} {r['records']:>13} {r['states']:>7} {r['wall_s']:>7.1f}  "
                      f"{r['drops']}", flush=True)
        return
    if a.replay:
        replay(a.replay)
        return
    print(f"{a.scenario} --scheme {a.scheme} seed {a.seed} {' '.join(a.set)}")
    print(f"{'tree':24} {'records':>9} {'trace MB':>9} {'peak MB: sensors':>17} {'iterations':>11} "
          f"{'run record':>11} {'end':>6} {'RSS MB: after LTI':>18} {'after iterations':>17} {'wall s':>8}  "
          f"{'summary':12} {'traces':12}")
    for _ in range(a.repeat):
        for tree in a.trees:
            r = run(tree.resolve(), a.scenario, a.scheme, a.seed, a.set)
            print(f"{str(tree):24} {r['records']:>9} {r['trace_mb']:>9.1f} {r['after_sensors_mb']:>17.0f} "
                  f"{r['after_iterations_mb']:>11.0f} {r['after_record_mb']:>11.0f} {r['peak_mb']:>6.0f} "
                  f"{r['rss_after_lti_mb']:>18.0f} {r['rss_after_iterations_mb']:>17.0f} {r['wall_s']:>8.1f}  "
                  f"{r['summary']:12} {r['traces']:12}", flush=True)


if __name__ == "__main__":
    main()
