"""Wall time of ``uavrel sim SCENARIO --compare`` on this checkout against another commit, side by side.

Both trees run in turn (A B A B ...) with the same Python, so machine load hits both alike; the
other commit is checked out into a temporary git worktree and run from there (its own ``uavrel``
package comes first on ``sys.path``). Prints every run's wall time and CPU time (user + system of
the run's process: what load on a shared machine changes least), the medians and the ratios::

    .venv/bin/python tools/bench_executor.py --against HEAD~1 --scenario scenarios/paper-100.yaml --repeat 2
    .venv/bin/python tools/bench_executor.py --against 0adcd6f --this-args "--only centralized,sequential,parallel,ripple"
"""

from __future__ import annotations

import argparse
import resource
import shlex
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_once(tree: Path, scenario: Path, out: Path, extra: list[str] = ()) -> tuple[float, float]:  # noqa: B006
    """(wall, CPU) seconds of one ``uavrel sim SCENARIO --compare EXTRA`` in ``tree``."""
    t0, c0 = time.perf_counter(), _children_cpu_s()
    r = subprocess.run([sys.executable, "-m", "uavrel.cli", "sim", str(scenario), "--compare", "-q", "--out", str(out), *extra],
                       cwd=tree, capture_output=True, text=True)
    dt, cpu = time.perf_counter() - t0, _children_cpu_s() - c0
    if r.returncode not in (0, 1):
        raise SystemExit(f"{tree}: uavrel sim exited {r.returncode}: {r.stderr.strip()[-500:]}")
    return dt, cpu


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--against", default="HEAD~1", help="the other commit (default HEAD~1)")
    p.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "paper-100.yaml")
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--this-args", default="", help="extra sim arguments for this checkout only, e.g. "
                   "'--only centralized,sequential,parallel,ripple' to run the configurations the other has")
    a = p.parse_args(argv)
    if a.repeat < 1:
        p.error("--repeat must be at least 1")
    # SIGTERM as SystemExit: subprocess.run then kills the running child and the worktree is removed
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    with tempfile.TemporaryDirectory(prefix="uavrel-bench-") as tmp:
        other = Path(tmp) / "other"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(other), a.against], check=True)
        try:
            times: dict[str, list[float]] = {"this": [], a.against: []}
            cpus: dict[str, list[float]] = {"this": [], a.against: []}
            for k in range(a.repeat):
                for name, tree in (("this", ROOT), (a.against, other)):
                    extra = shlex.split(a.this_args) if name == "this" else []
                    dt, cpu = run_once(tree, a.scenario.resolve(), Path(tmp) / f"{name.replace('/', '_')}-{k}", extra)
                    times[name].append(dt)
                    cpus[name].append(cpu)
                    print(f"run {k + 1} {name:>10}: wall {dt:7.2f} s, CPU {cpu:7.2f} s", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(other)], check=False)
    for what, vals in (("wall", times), ("CPU", cpus)):
        med = {k: statistics.median(v) for k, v in vals.items()}
        print(f"median {what} time: this {med['this']:.2f} s, {a.against} {med[a.against]:.2f} s, "
              f"ratio this / {a.against} = {med['this'] / med[a.against]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
