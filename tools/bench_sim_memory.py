"""Peak memory of one ``uavrel sim`` scheme run, for source trees side by side.

Each run is a fresh subprocess (``PYTHONPATH`` = the tree) that builds the scenario's sensors,
runs the scheme in the in-process executor and its run record, and prints the peak resident set
(``VmHWM`` of /proc/self/status) after the sensors, after the iterations and at the end, with the
number of trace records and the wall time. The trees run interleaved (tree A, tree B, tree A, ...)
so machine load hits both alike.

    python tools/bench_sim_memory.py --trees /work/main . --scenario scenarios/paper-20.yaml --scheme dgs
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, sys, time
from pathlib import Path
from uavrel.blas import pin_blas_threads
pin_blas_threads(force=True)
from uavrel.scenario import load_scenario
from uavrel.experiment import Experiment
from uavrel.sim import InProcessExecutor

def hwm_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM"):
            return int(line.split()[1]) / 1024
    return float("nan")   # no /proc (not Linux): the figure is missing, not wrong

scenario, scheme, seed, over = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
s = load_scenario(Path(scenario), [f"seed={seed}", *over])
exp = Experiment(s)
exp.centralized()
out = {"after_sensors_mb": hwm_mb()}
t0 = time.perf_counter()
ex = InProcessExecutor(exp.s, exp.suite, scheme=scheme, model="pbm")
ex.run_lti()
ph = ex.pending
while ph is not None:
    ex.step(ph)
    ph = ex.planner.next_phase()
out["after_iterations_mb"] = hwm_mb()
out["records"] = sum(t.count if hasattr(t, "count") else len(t.records)   # a tree whose traces hold dicts
                     for t in [ex.sched_trace, *ex.traces.values()])
rec = ex.finish()
out["peak_mb"] = hwm_mb()
out["wall_s"] = time.perf_counter() - t0
out["virtual_ms"] = rec.virtual_ms
print(json.dumps(out))
"""


def run(tree: Path, scenario: str, scheme: str, seed: int, over: list[str]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    p = subprocess.run([sys.executable, "-c", CHILD, scenario, scheme, str(seed), *over], env=env,
                       capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", nargs="+", type=Path, default=[Path(".")])
    ap.add_argument("--scenario", default="scenarios/paper-20.yaml")
    ap.add_argument("--scheme", default="dgs")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--set", nargs="*", default=[], help="scenario overrides, key=value")
    a = ap.parse_args()
    print(f"{a.scenario} --scheme {a.scheme} seed {a.seed}")
    print(f"{'tree':30} {'records':>9} {'sensors MB':>11} {'iterations MB':>14} {'peak MB':>9} {'wall s':>8}")
    for _ in range(a.repeat):
        for tree in a.trees:
            r = run(tree.resolve(), a.scenario, a.scheme, a.seed, a.set)
            print(f"{str(tree):30} {r['records']:>9} {r['after_sensors_mb']:>11.0f} {r['after_iterations_mb']:>14.0f} "
                  f"{r['peak_mb']:>9.0f} {r['wall_s']:>8.1f}", flush=True)


if __name__ == "__main__":
    main()
