"""Swarm benchmark: spawn time, time to converge, peak RSS per agent, next to the reference executor.

For each scenario it runs ``uavrel swarm up`` (N agents + 1 scheduler as real processes)
and ``uavrel sim`` (in-process reference) with the same seed and scheme, and prints:
processes, spawn time (Popen of all agents), time until every agent registered and was
ready, wall time of the phases, total wall time, peak RSS per agent (mean / max, from
each agent's own getrusage), peak PSS (its share of shared pages) and USS (pages private to
it) per agent, sampled from ``/proc/PID/smaps_rollup`` twice a second while the swarm runs,
virtual time, packets and RMSE of both executors. The PSS figures are what
:mod:`uavrel.runtime.memguard` estimates a swarm's memory from.

    OPENBLAS_NUM_THREADS=1 python tools/bench_swarm.py                     # quickstart, paper-20
    OPENBLAS_NUM_THREADS=1 python tools/bench_swarm.py scenarios/paper-100.yaml --scheme ripple
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from uavrel.blas import blas_env
from uavrel.trace import read_trace

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, **blas_env()}


def _cli(args: list[str], timeout_s: float) -> int:
    p = subprocess.run([sys.executable, "-m", "uavrel.cli", *args], env=ENV, cwd=ROOT, timeout=timeout_s,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if p.returncode not in (0, 1):
        sys.stderr.write(p.stderr)
    return p.returncode


def _children(pid: int) -> dict[int, str]:
    """Direct children of ``pid``: PID -> command line."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat[stat.rindex(")") + 2:].split()[1])
            if ppid == pid:
                out[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError):
            continue
    return out


def _rollup(pid: int) -> dict[str, float] | None:
    """RSS, PSS and USS of ``pid`` in MB (None once it is gone)."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return None
    kb = {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].endswith(":") and parts[1].isdigit():
            kb[parts[0][:-1]] = int(parts[1])
    uss = kb.get("Private_Clean", 0) + kb.get("Private_Dirty", 0)
    return {"rss": kb.get("Rss", 0) / 1024, "pss": kb.get("Pss", 0) / 1024, "uss": uss / 1024}


class Sampler(threading.Thread):
    """Peak memory of ``pid`` and every child of it, by role (``launcher`` / ``agent`` / ``scheduler`` /
    ``other``)."""

    def __init__(self, pid: int, period_s: float = 0.5) -> None:
        super().__init__(daemon=True)
        self.pid, self.period_s = pid, period_s
        self.peak: dict[int, dict[str, float]] = {}
        self.role: dict[int, str] = {}
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            for c, cmd in {self.pid: "launcher", **_children(self.pid)}.items():
                m = _rollup(c)
                if m is None:
                    continue
                self.role.setdefault(c, "launcher" if c == self.pid else "agent" if "agents.uav" in cmd else
                                     "scheduler" if "agents.scheduler" in cmd else "other")
                p = self.peak.setdefault(c, dict.fromkeys(m, 0.0))
                for k, v in m.items():
                    p[k] = max(p[k], v)
            self.done.wait(self.period_s)


def _swarm(args: list[str], timeout_s: float) -> tuple[int, Sampler]:
    """``uavrel swarm up ...`` with its children's memory sampled."""
    p = subprocess.Popen([sys.executable, "-m", "uavrel.cli", *args], env=ENV, cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    sampler = Sampler(p.pid)
    sampler.start()
    try:
        _, err = p.communicate(timeout=timeout_s)
    except BaseException:
        p.terminate()           # the launcher stops its own children on SIGTERM
        p.wait()
        raise
    finally:
        sampler.done.set()
        sampler.join()
    if p.returncode not in (0, 1):
        sys.stderr.write(err)
    return p.returncode, sampler


def _trace(path: Path) -> list[dict]:
    return list(read_trace(path))


def bench(scenario: Path, scheme: str | None, extra: list[str], out: Path) -> dict:
    opts = (["--scheme", scheme] if scheme else []) + extra
    sw, sim = out / f"{scenario.stem}-swarm", out / f"{scenario.stem}-sim"
    n_guess = 200
    rc_sw, mem = _swarm(["swarm", "up", str(scenario), "--out", str(sw), "-q", *opts], 120 + 10 * n_guess)
    rc_sim = _cli(["sim", str(scenario), "--out", str(sim), "-q", *opts], 60 + 10 * n_guess)
    row = {"scenario": scenario.stem, "rc_swarm": rc_sw, "rc_sim": rc_sim}
    if not (sw / "summary.json").exists():
        return row
    a = json.loads((sw / "summary.json").read_text())
    b = json.loads((sim / "summary.json").read_text()) if (sim / "summary.json").exists() else {}
    sched = _trace(sw / "trace" / "scheduler.jsonl")
    ready = next((e["wait_s"] for e in sched if e["ev"] == "all_ready"), float("nan"))
    rss = [e["peak_rss_mb"] for p in sorted((sw / "trace").glob("uav-*.jsonl")) for e in _trace(p)
           if e["ev"] == "final" and "peak_rss_mb" in e]
    row.update({
        "n": a["n_uavs"], "processes": a["n_uavs"] + 1, "spawn_s": a["swarm"]["spawn_s"], "ready_s": ready,
        "phases_wall_s": a["swarm"]["run_wall_s"], "wall_s": a["wall_time_s"],
        "rss_mean_mb": sum(rss) / max(len(rss), 1), "rss_max_mb": max(rss, default=float("nan")),
        "converged": (a["converged"], b.get("converged")), "virtual_ms": (a["virtual_time_ms"], b.get("virtual_time_ms")),
        "packets": (a["packets"]["init_total"] + a["packets"]["iteration_total"],
                    b["packets"]["init_total"] + b["packets"]["iteration_total"] if b else None),
        "rmse_t_m": (a["rmse_t_m"], b.get("rmse_t_m")), "rmse_r_deg": (a["rmse_r_deg"], b.get("rmse_r_deg")),
        "sim_wall_s": b.get("wall_time_s"),
    })
    for k in ("pss", "uss"):
        v = [m[k] for c, m in mem.peak.items() if mem.role.get(c) == "agent"]
        row[f"{k}_median_mb"], row[f"{k}_max_mb"] = (statistics.median(v), max(v)) if v else (float("nan"),) * 2
    for role in ("launcher", "scheduler"):
        row[f"{role}_pss_mb"] = max((m["pss"] for c, m in mem.peak.items() if mem.role.get(c) == role),
                                    default=float("nan"))
    return row


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenarios", nargs="*", type=Path,
                    default=[ROOT / "scenarios" / "quickstart.yaml", ROOT / "scenarios" / "paper-20.yaml"])
    ap.add_argument("--scheme", default=None)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--keep", type=Path, default=None, help="keep the run directories here")
    a = ap.parse_args()
    extra = [x for s in a.sets for x in ("--set", s)]
    with tempfile.TemporaryDirectory() as tmp:
        out = a.keep or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        for sc in a.scenarios:
            r = bench(sc, a.scheme, extra, out)
            if "n" not in r:
                print(f"{r['scenario']}: swarm failed (rc {r['rc_swarm']})")
                continue
            f = lambda v: "n/a" if v is None else f"{v:.1f}"  # noqa: E731
            print(f"{r['scenario']}: {r['processes']} processes; spawn {r['spawn_s']:.2f} s; all ready after "
                  f"{f(r['ready_s'])} s; phases {f(r['phases_wall_s'])} s; total wall {f(r['wall_s'])} s "
                  f"(sim {f(r['sim_wall_s'])} s); exit codes swarm {r['rc_swarm']} sim {r['rc_sim']}")
            print(f"  peak RSS per agent: mean {r['rss_mean_mb']:.0f} MB, max {r['rss_max_mb']:.0f} MB (target < 150)")
            print(f"  peak PSS per agent: median {r['pss_median_mb']:.0f} MB, max {r['pss_max_mb']:.0f} MB; "
                  f"USS median {r['uss_median_mb']:.0f} MB, max {r['uss_max_mb']:.0f} MB; "
                  f"launcher PSS {r['launcher_pss_mb']:.0f} MB, scheduler PSS {r['scheduler_pss_mb']:.0f} MB")
            for k in ("converged", "virtual_ms", "packets", "rmse_t_m", "rmse_r_deg"):
                sw, sim = r[k]
                print(f"  {k:<11} swarm {sw!s:>12}   sim {sim!s:>12}")


if __name__ == "__main__":
    main()
