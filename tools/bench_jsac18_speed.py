"""Cost of the 2018 paper's trials (``uavrel paper jsac18-*``): this checkout against another
revision, side by side in one run, and whether the two give the same results.

For each trial (one static topology of Fig. 7 and one tracking run of Tables III-IV) the
tool runs the benchmark's trial function once under the other revision's ``uavrel/``
(extracted with ``git archive`` into a temporary folder) and once under this checkout's, in
fresh processes, alternating between the two (``--repeats`` rounds), so machine load hits
both alike. Per method it prints the CPU seconds (``time.process_time``, the trial's own
per-method clock: it counts only this process's work, so other jobs on the machine do not
inflate it) of the fastest round, and the largest absolute difference of the results (the
per-slot mean error of a tracking method, every node's error of a static method; metres,
as stored in the trial cache, rounded to 0.1 mm there). Finally the CPU of the full tables
is estimated from the measured trials: the trial count of each command times the CPU of
that setting's trial.

    python tools/bench_jsac18_speed.py                 # against where this branch left main
    python tools/bench_jsac18_speed.py --base main --tracking 55:1,45:5 --static 40,75 --repeats 2
    python tools/bench_jsac18_speed.py --slots 20          # a quick look

BLAS is pinned to one thread (as in the trial workers).
"""

from __future__ import annotations

from uavrel.blas import blas_env, pin_blas_threads  # noqa: E402

pin_blas_threads(force=True)

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tarfile  # noqa: E402
import tempfile  # noqa: E402
from io import BytesIO  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

#: runs in a fresh interpreter with PYTHONPATH at one revision; prints the trial as JSON
CHILD = r"""
import json, sys, time
from dataclasses import replace
from uavrel.blas import pin_blas_threads
pin_blas_threads(force=True)
from uavrel.formation.bench import MethodConfigs, StaticSettings, TrackingSettings, static_trial, tracking_trial
from uavrel.formation.generate import ExpandingConfig
kind, R, sigma, slots = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
t0 = time.process_time()
if kind == "static":
    rec = static_trial(StaticSettings(), R, sigma, 0, MethodConfigs(), clock=time.process_time)
    res = rec["errors"]
else:
    motion = ExpandingConfig() if slots <= 0 else replace(ExpandingConfig(), slots=slots)
    rec = tracking_trial(TrackingSettings(motion=motion), R, sigma, 0, MethodConfigs(), clock=time.process_time)
    res = rec["per_slot"]
print(json.dumps({"cpu_s": rec["time_s"], "total_s": time.process_time() - t0, "results": res}))
"""


def extract(rev: str, dest: Path) -> None:
    """``uavrel/`` of ``rev`` into ``dest`` (git archive: no checkout, no worktree)."""
    blob = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "uavrel"], check=True,
                          capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(blob)) as tar:
        tar.extractall(dest, filter="data")


def run_child(tree: Path, kind: str, R: float, sigma: float, slots: int) -> dict:
    env = {**os.environ, **blas_env(), "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", CHILD, kind, f"{R:g}", f"{sigma:g}", str(slots)],
                         env=env, check=True, capture_output=True, text=True, cwd=str(tree)).stdout
    return json.loads(out.strip().splitlines()[-1])


def max_diff(a: dict, b: dict) -> dict[str, float]:
    out = {}
    for m in a:
        if m in b and len(a[m]) == len(b[m]):
            out[m] = max((abs(x - y) for x, y in zip(a[m], b[m])), default=0.0)
        else:
            out[m] = float("nan")
    return out


def pairs(text: str) -> list[tuple[float, float]]:
    return [(float(a), float(b)) for a, b in (p.split(":") for p in text.split(",") if p.strip())]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="", help="revision to compare against (default: where this "
                                                 "branch left main, git merge-base main HEAD)")
    ap.add_argument("--tracking", default="45:5", help="tracking R:sigma settings, one trial each ('' for none)")
    ap.add_argument("--static", default="50", help="static radii at sigma 1 m, one topology each ('' for none)")
    ap.add_argument("--slots", type=int, default=0, help="tracking slots (0: the regime's 100)")
    ap.add_argument("--repeats", type=int, default=1, help="alternating rounds; the fastest is kept")
    a = ap.parse_args(argv)
    try:
        base_rev = a.base or subprocess.run(["git", "-C", str(ROOT), "merge-base", "main", "HEAD"], check=True,
                                            capture_output=True, text=True).stdout.strip()
        rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", base_rev], check=True,
                             capture_output=True, text=True).stdout.strip()
    except subprocess.CalledProcessError:
        print(f"bench_jsac18_speed: unknown revision {a.base!r}", file=sys.stderr)
        return 2
    trials = [("tracking", R, s) for R, s in pairs(a.tracking)] + \
             [("static", float(R), 1.0) for R in a.static.split(",") if R.strip()]
    with tempfile.TemporaryDirectory(prefix="bench-jsac18-") as tmp:
        base = Path(tmp)
        extract(rev, base)
        here = ROOT
        best: dict[tuple, dict[str, dict]] = {}
        for _ in range(max(a.repeats, 1)):
            for t in trials:
                for name, tree in (("base", base), ("this", here)):
                    r = run_child(tree, *t, a.slots)
                    old = best.setdefault(t, {}).get(name)
                    if old is None or r["total_s"] < old["total_s"]:
                        best[t][name] = r
    print(f"CPU seconds per trial (process_time, fastest of {max(a.repeats, 1)}), {rev} vs this "
          f"checkout; slots {a.slots or 100}\n")
    est = {"base": 0.0, "this": 0.0}
    for t, r in best.items():
        kind, R, s = t
        b, h = r["base"], r["this"]
        d = max_diff(b["results"], h["results"])
        print(f"{kind} R = {R:g} m, sigma = {s:g} m: total {b['total_s']:.1f} s -> {h['total_s']:.1f} s "
              f"(x{b['total_s'] / max(h['total_s'], 1e-9):.2f})")
        print(f"  {'method':<14}{rev:>10}{'this':>10}{'speed-up':>10}{'max |diff| m':>14}")
        for m in b["cpu_s"]:
            bo, ne = b["cpu_s"][m], h["cpu_s"].get(m, float("nan"))
            print(f"  {m:<14}{bo:>10.2f}{ne:>10.2f}{bo / max(ne, 1e-9):>10.2f}{d.get(m, float('nan')):>14.4g}")
        # full tables: jsac18-table3/table4/fig10 share 30 runs x 4 settings; fig7 30 topologies x 24 settings
        n = 30 if kind == "tracking" else 30 * 24
        share = (len([x for x in best if x[0] == kind]))
        for name in est:
            est[name] += n * r[name]["total_s"] * (4 if kind == "tracking" else 1) / share
    print(f"\nestimated CPU of the full tables (jsac18-table3/4 and fig10 share their 120 tracking trials; "
          f"fig7 has 720), from the settings measured above: {rev} {est['base'] / 3600:.2f} h, "
          f"this {est['this'] / 3600:.2f} h")
    return 0


if __name__ == "__main__":
    sys.exit(main())
