"""Swarm benchmark: ``uavrel swarm up --spawn exec`` and ``--spawn fork`` side by side, in one run,
next to ``uavrel sim`` (the in-process reference) on the same scenario, scheme and seed.

For each scenario it runs the reference, then the swarm with exec'd agents, then with agents
forked from the launcher (uavrel/runtime/zygote.py), one after the other, and prints per spawn
mode: spawn time (starting every agent), time from the first agent's start until every agent was
ready, wall time of the phases, the launcher's total wall time and the command's end-to-end wall
time against the reference's; per agent the median and max of peak RSS, PSS (its share of shared
pages) and USS (pages private to it), sampled from ``/proc/PID/smaps_rollup`` twice a second while
the swarm runs; the launcher's and the scheduler's peak PSS and the peak of the swarm's total PSS
(every process of it summed in one sample: what the machine held), and the launcher's peak PSS
and USS apart while no agent is alive (it alone maps its heap: measuring every UAV before the
first fork, merging the traces after the last exit) and while every agent runs (they share that
heap, so their PSS holds most of it); virtual time, packets and RMSE
against the reference; where the phases' wall time went (LTI and iteration phases, and the TDMA
slot barrier: from a sender's ``sent`` record to the next slot's grant at its sender, from the
agents' traces); and the CPU time of each command (every process it waited for) and, as sampled,
of the agents summed, the scheduler and the launcher; the sampled CPU split by stage (start-up:
the first agent's start to every agent ready; LTI phases; iteration phases; from the stop to the
end) and by process role and thread (each process's main thread, and its other threads: Zenoh's
runtime, and handler threads where handlers run on threads of their own), and the agents' CPU in
the phases per radio message that reached an agent (delivered or dropped after arriving). The wall ratios are printed three ways: the
launcher's wall time (start-up and phases) and the phases' wall time against ``uavrel sim``'s wall
time (its phases), and the two commands end to end (both measure every UAV first). The PSS figures are what :mod:`uavrel.runtime.memguard` estimates a swarm's
memory from. A forked agent's RSS counts every page of the launcher it maps, shared or not, so
compare PSS and USS between the modes, not RSS. Wall and ready times depend on the machine's load:
the 1-minute load average is printed before and after each run.

    OPENBLAS_NUM_THREADS=1 python tools/bench_swarm.py                     # quickstart, paper-20
    OPENBLAS_NUM_THREADS=1 python tools/bench_swarm.py scenarios/paper-100.yaml --scheme ripple
    python tools/bench_swarm.py scenarios/quickstart.yaml --spawn fork      # one mode only
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from uavrel.blas import blas_env
from uavrel.trace import read_trace

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, **blas_env()}


def _load() -> float:
    return os.getloadavg()[0]


def _cpu_children_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _timed(argv: list[str], timeout_s: float, sample: bool) -> tuple[int, float, "Sampler | None", str, float]:
    """``python -m uavrel.cli ARGV`` to the end: exit code, end-to-end wall time (s), the memory
    sampler of its children (``sample``), its stderr and the CPU time (s) of the command and every
    process it waited for (a launcher waits for its scheduler and agents)."""
    cpu0 = _cpu_children_s()
    t0 = time.monotonic()
    p = subprocess.Popen([sys.executable, "-m", "uavrel.cli", *argv], env=ENV, cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    sampler = Sampler(p.pid) if sample else None
    if sampler is not None:
        sampler.cpu_sampler = CpuSampler(p.pid)
        sampler.start()
        sampler.cpu_sampler.start()
    try:
        _, err = p.communicate(timeout=timeout_s)
    except BaseException:
        p.terminate()           # the launcher stops its own children on SIGTERM
        p.wait()
        raise
    finally:
        if sampler is not None:
            for t in (sampler, sampler.cpu_sampler):
                t.done.set()
                t.join()
    wall = time.monotonic() - t0
    if p.returncode not in (0, 1):
        sys.stderr.write(err)
    return p.returncode, wall, sampler, err, _cpu_children_s() - cpu0


def _children(pid: int) -> dict[int, tuple[str, str]]:
    """Direct children of ``pid``: PID -> (command line, comm)."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat[stat.rindex(")") + 2:].split()[1])
            if ppid == pid:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                out[int(d.name)] = (cmd, (d / "comm").read_text().strip())
        except (OSError, ValueError):
            continue
    return out


def _cpu_s(pid: int) -> float | None:
    """User + system CPU time of ``pid`` so far (s), None once it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    f = stat[stat.rindex(")") + 2:].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


def _main_thread_cpu_s(pid: int) -> float | None:
    """User + system CPU time (s) of ``pid``'s main thread (the one it started with), None once it
    is gone; the process's other threads are Zenoh's runtime and, for handlers on Python threads,
    one thread per subscription (two reads per process, however many threads it has, so sampling
    costs every mode alike)."""
    try:
        stat = Path(f"/proc/{pid}/task/{pid}/stat").read_text()
    except OSError:
        return None
    f = stat[stat.rindex(")") + 2:].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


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


def _role(cmd: str, comm: str) -> str:
    """A child of the launcher: an exec'd agent runs ``agents.uav``; a forked one keeps the
    launcher's command line and is named ``uav-NNN`` (uavrel.runtime.procs.fork_child)."""
    if "agents.scheduler" in cmd:
        return "scheduler"
    if "agents.uav" in cmd or comm.startswith("uav-"):
        return "agent"
    return "other"


class Sampler(threading.Thread):
    """Peak memory of ``pid`` and every child of it, by role (``launcher`` / ``agent`` / ``scheduler`` /
    ``other``), and the peak over samples of the total PSS of them all."""

    def __init__(self, pid: int, period_s: float = 0.5) -> None:
        super().__init__(daemon=True)
        self.pid, self.period_s = pid, period_s
        self.peak: dict[int, dict[str, float]] = {}
        self.role: dict[int, str] = {}
        self.total_pss_mb = 0.0
        self.max_procs = 0
        self.cpu: dict[int, float] = {}       # last CPU time seen per process (s)
        #: the launcher's (agents alive, PSS, USS) in each sample: :meth:`launcher_split`
        self.launcher: list[tuple[int, float, float]] = []
        self.done = threading.Event()
        self.cpu_sampler: CpuSampler | None = None     # started beside it by _timed

    def run(self) -> None:
        while not self.done.is_set():
            total, n = 0.0, 0
            kids = _children(self.pid)
            n_agents, mine = 0, None     # agents alive in this sample (a zombie maps nothing), the launcher's
            for c, (cmd, comm) in {self.pid: ("", "launcher"), **kids}.items():
                m = _rollup(c)
                if m is None:
                    continue
                if c == self.pid:
                    mine = m
                elif m["rss"] > 0 and _role(cmd, comm) == "agent":
                    n_agents += 1
                cpu = _cpu_s(c)
                if cpu is not None:
                    self.cpu[c] = cpu
                total, n = total + m["pss"], n + 1
                self.role.setdefault(c, "launcher" if c == self.pid else _role(cmd, comm))
                p = self.peak.setdefault(c, dict.fromkeys(m, 0.0))
                for k, v in m.items():
                    p[k] = max(p[k], v)
            if mine is not None:
                self.launcher.append((n_agents, mine["pss"], mine["uss"]))
            self.total_pss_mb = max(self.total_pss_mb, total)
            self.max_procs = max(self.max_procs, n)
            self.done.wait(self.period_s)

    def launcher_split(self) -> dict[str, tuple[float, float]]:
        """The launcher's peak (PSS, USS) in MB over the samples with no agent alive (before the
        first fork, after the last exit: it alone maps its heap) and over those with every agent
        alive (the most seen in one sample: they share its heap)."""
        most = max((k for k, _, _ in self.launcher), default=0)
        out = {}
        for name, want in (("alone", 0), ("all agents up", most)):
            got = [(p, u) for k, p, u in self.launcher if k == want]
            out[name] = (max(p for p, _ in got), max(u for _, u in got)) if got else (float("nan"),) * 2
        return out


class CpuSampler(threading.Thread):
    """CPU time of ``pid`` and every child of it by role and thread (each process's main thread,
    and its other threads), summed per sample, every ``period_s`` (two ``stat`` reads per process,
    so it samples far more often than :class:`Sampler`'s ``smaps_rollup``, and costs every mode
    alike however many threads a process has)."""

    def __init__(self, pid: int, period_s: float = 0.25) -> None:
        super().__init__(daemon=True)
        self.pid, self.period_s = pid, period_s
        #: last CPU time (s) seen per process by "role/thread" (agent/main, agent/other threads,
        #: scheduler/..., launcher/...), and its sums by time: :meth:`cpu_between`
        self.threads: dict[int, dict[str, float]] = {}
        self.role: dict[int, str] = {}
        self.series: list[tuple[int, dict[str, float]]] = []
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            t = time.time_ns()
            for c, (cmd, comm) in {self.pid: ("", "launcher"), **_children(self.pid)}.items():
                cpu, main = _cpu_s(c), _main_thread_cpu_s(c)
                if cpu is not None and main is not None:
                    # a process keeps the role it had when first seen: an exiting one's command
                    # line reads empty, which would move all its CPU to "other"
                    role = self.role.setdefault(c, "launcher" if c == self.pid else _role(cmd, comm))
                    self.threads[c] = {f"{role}/main": main, f"{role}/other threads": max(cpu - main, 0.0)}
            sums: dict[str, float] = {}
            for per in self.threads.values():
                for kind, v in per.items():
                    sums[kind] = sums.get(kind, 0.0) + v
            self.series.append((t, sums))
            self.done.wait(self.period_s)

    def cpu_between(self, t0_ns: int, t1_ns: int) -> dict[str, float]:
        """CPU (s) by "role/kind" from the last sample before ``t0_ns`` to the last before ``t1_ns``
        (wall clock, as the traces' ``w_ns``)."""
        def at(t: int) -> dict[str, float]:
            got: dict[str, float] = {}
            for ts, v in self.series:
                if ts > t:
                    break
                got = v
            return got
        a, b = at(t0_ns), at(t1_ns)
        return {k: b.get(k, 0.0) - a.get(k, 0.0) for k in b}


def _trace(path: Path) -> list[dict]:
    return list(read_trace(path))


def _med_max(v: list[float]) -> tuple[float, float]:
    return (statistics.median(v), max(v)) if v else (float("nan"), float("nan"))


def bench_swarm(scenario: Path, opts: list[str], spawn: str, out: Path, timeout_s: float) -> dict:
    """One ``swarm up --spawn SPAWN`` run and its figures."""
    sw = out / f"{scenario.stem}-swarm-{spawn}"
    load0 = _load()
    rc, wall, mem, _, cpu = _timed(["swarm", "up", str(scenario), "--out", str(sw), "-q", "--spawn", spawn,
                                    "--no-memory-check", *opts], timeout_s, sample=True)
    row: dict = {"spawn": spawn, "rc": rc, "cmd_wall_s": wall, "cmd_cpu_s": cpu, "load": (load0, _load())}
    if not (sw / "summary.json").exists():
        return row
    a = json.loads((sw / "summary.json").read_text())
    sched = _trace(sw / "trace" / "scheduler.jsonl")
    ready = next((e for e in sched if e["ev"] == "all_ready"), None)
    started = a["swarm"].get("spawn_started_ns")
    row.update({
        "summary": a, "n": a["n_uavs"], "spawn_s": a["swarm"]["spawn_s"],
        "ready_since_sched_s": ready["wait_s"] if ready else float("nan"),
        "ready_since_spawn_s": (ready["w_ns"] - started) / 1e9 if ready and started else float("nan"),
        "phases_wall_s": a["swarm"]["run_wall_s"], "wall_s": a["wall_time_s"],
        "total_pss_mb": mem.total_pss_mb, "max_procs": mem.max_procs,
    })
    for k in ("rss", "pss", "uss"):
        row[f"{k}_median_mb"], row[f"{k}_max_mb"] = _med_max(
            [m[k] for c, m in mem.peak.items() if mem.role.get(c) == "agent"])
    row["n_sampled_agents"] = sum(1 for r in mem.role.values() if r == "agent")
    for role in ("launcher", "scheduler"):
        row[f"{role}_pss_mb"] = max((m["pss"] for c, m in mem.peak.items() if mem.role.get(c) == role),
                                    default=float("nan"))
    row["launcher_split"] = mem.launcher_split()
    # CPU by role, as last sampled (a process's final half second is missed)
    for role in ("launcher", "scheduler", "agent"):
        row[f"{role}_cpu_s"] = sum(v for c, v in mem.cpu.items() if mem.role.get(c) == role)
    row.update(_phase_breakdown(sw))
    row["stage_cpu"] = _stage_cpu(mem.cpu_sampler, sched, started)
    return row


#: The stages of a swarm run the CPU figures are split into, by the scheduler's trace.
STAGES = ("start-up", "LTI", "iterations", "stop")


def _stage_cpu(mem: "CpuSampler", sched: list[dict], started_ns: int | None) -> dict:
    """CPU (s) by role and thread (main, other) in each stage: start-up (the first agent's start
    to ``all_ready``), LTI phases, iteration phases, and from ``stop`` to the last sample (the
    agents' exit, the launcher's summary); and each stage's wall time."""
    ph = [e for e in sched if e["ev"] == "phase"]
    ready = next((e["w_ns"] for e in sched if e["ev"] == "all_ready"), None)
    stop = next((e["w_ns"] for e in sched if e["ev"] == "stop"), None)
    lti = [e["w_ns"] for e in ph if e["kind"] in ("lti", "lti_graph")]
    if not (started_ns and ready and stop and mem.series):
        return {}
    lti_end = max(lti) if lti else ready
    cuts = [started_ns, ready, lti_end, stop, mem.series[-1][0]]
    return {name: {"wall_s": (b - a) / 1e9, **mem.cpu_between(a, b)}
            for name, a, b in zip(STAGES, cuts, cuts[1:])}


def _phase_breakdown(run: Path) -> dict:
    """Where the phases' wall time went: LTI and iteration phases (the scheduler's ``phase``
    records), and per TDMA slot the time from a sender's ``sent`` record to the next slot's grant
    arriving at its sender (the scheduler hearing the radio message, granting, the grant's
    delivery: the slot barrier), from the agents' traces."""
    sched = _trace(run / "trace" / "scheduler.jsonl")
    ph = [e for e in sched if e["ev"] == "phase"]
    out = {"lti_wall_s": sum(e["wall_ms"] for e in ph if e["kind"] in ("lti", "lti_graph")) / 1e3,
           "iter_wall_s": sum(e["wall_ms"] for e in ph if e["kind"] not in ("lti", "lti_graph")) / 1e3,
           "slots": sum(e["slots"] for e in ph)}
    #: radio messages that reached an agent: delivered (``recv``) or dropped after arriving (not
    #: out of range, which are traced without being received, nor missing)
    out["radio_rx"] = 0
    opened: dict[int, list[int]] = {}     # phase -> when each sender got the grant it sent on
    sent: dict[int, list[int]] = {}
    for f in sorted((run / "trace").glob("uav-*.jsonl")):
        last_grant: dict[int, int] = {}
        for e in _trace(f):
            if e["ev"] == "ctrl" and e.get("op") == "grant" and e.get("dir") == "rx":
                last_grant[e["phase"]] = e["w_ns"]
            elif e["ev"] == "recv" or (e["ev"] == "drop" and "src" in e and "bytes" in e
                                       and e.get("cause") not in ("out_of_range", "transport")):
                out["radio_rx"] += 1
            if e["ev"] == "sent":
                sent.setdefault(e["phase"], []).append(e["w_ns"])
                if e["phase"] in last_grant:
                    opened.setdefault(e["phase"], []).append(last_grant[e["phase"]])
    barrier = []
    for p, gs in opened.items():
        ss = sorted(sent.get(p, []))
        for g in sorted(gs)[1:]:
            prev = [t for t in ss if t < g]
            if prev:
                barrier.append((g - prev[-1]) / 1e6)
    out["slot_barrier_ms"] = _med_max(barrier)[0] if barrier else float("nan")
    out["slot_barrier_s"] = sum(barrier) / 1e3
    return out


def bench(scenario: Path, scheme: str | None, extra: list[str], out: Path, spawns: list[str]) -> tuple[dict, list[dict]]:
    opts = (["--scheme", scheme] if scheme else []) + extra
    sim = out / f"{scenario.stem}-sim"
    timeout_s = 3600.0
    load0 = _load()
    rc, wall, _, _, cpu = _timed(["sim", str(scenario), "--out", str(sim), "-q", *opts], timeout_s, sample=False)
    ref = {"rc": rc, "cmd_wall_s": wall, "cmd_cpu_s": cpu, "load": (load0, _load())}
    if (sim / "summary.json").exists():
        ref["summary"] = json.loads((sim / "summary.json").read_text())
    return ref, [bench_swarm(scenario, opts, s, out, timeout_s) for s in spawns]


def _print(scenario: Path, ref: dict, rows: list[dict]) -> None:
    f = lambda v: "n/a" if v is None else f"{v:.1f}"  # noqa: E731
    b = ref.get("summary", {})
    print(f"{scenario.stem}: sim: exit {ref['rc']}, wall {f(b.get('wall_time_s'))} s (command {ref['cmd_wall_s']:.1f} s, "
          f"CPU {ref['cmd_cpu_s']:.1f} s), load {ref['load'][0]:.1f} -> {ref['load'][1]:.1f}")
    for r in rows:
        if "n" not in r:
            print(f"  swarm --spawn {r['spawn']}: failed (exit {r['rc']}), load {r['load'][0]:.1f} -> {r['load'][1]:.1f}")
            continue
        a = r["summary"]
        ratio = r["cmd_wall_s"] / ref["cmd_wall_s"] if ref["cmd_wall_s"] else float("nan")
        print(f"  swarm --spawn {r['spawn']}: {r['n'] + 1} processes; exit {r['rc']}; spawn {r['spawn_s']:.2f} s; "
              f"all ready {r['ready_since_spawn_s']:.1f} s after the first agent's start "
              f"({r['ready_since_sched_s']:.1f} s after the scheduler's); phases {f(r['phases_wall_s'])} s; "
              f"launcher wall {r['wall_s']:.1f} s; command {r['cmd_wall_s']:.1f} s = {ratio:.2f} x sim's; "
              f"load {r['load'][0]:.1f} -> {r['load'][1]:.1f}")
        print(f"    per agent ({r['n_sampled_agents']} sampled), peak MB median / max: RSS {r['rss_median_mb']:.0f} / "
              f"{r['rss_max_mb']:.0f}, PSS {r['pss_median_mb']:.1f} / {r['pss_max_mb']:.1f}, "
              f"USS {r['uss_median_mb']:.1f} / {r['uss_max_mb']:.1f}; launcher PSS {r['launcher_pss_mb']:.0f}, "
              f"scheduler PSS {r['scheduler_pss_mb']:.0f}; swarm total PSS peak {r['total_pss_mb']:.0f} MB "
              f"({r['max_procs']} processes)")
        ls = r["launcher_split"]
        print(f"    launcher peak PSS / USS MB: alone (before the first fork, after the agents exit) "
              f"{ls['alone'][0]:.0f} / {ls['alone'][1]:.0f}, while every agent runs "
              f"{ls['all agents up'][0]:.0f} / {ls['all agents up'][1]:.0f}")
        sim_wall = b.get("wall_time_s") or float("nan")
        print(f"    wall against sim's: launcher {r['wall_s'] / sim_wall:.2f} x sim's wall (the phases of both, "
              f"and the swarm's start-up); phases {r['phases_wall_s'] / sim_wall:.2f} x; command {ratio:.2f} x")
        print(f"    phases: LTI {r['lti_wall_s']:.1f} s, iterations {r['iter_wall_s']:.1f} s, {r['slots']} TDMA slots; "
              f"slot barrier (sent -> next grant at its sender) median {r['slot_barrier_ms']:.1f} ms, "
              f"{r['slot_barrier_s']:.1f} s in all")
        print(f"    CPU: command {r['cmd_cpu_s']:.1f} s (sim's {ref['cmd_cpu_s']:.1f} s); as sampled: agents "
              f"{r['agent_cpu_s']:.1f} s summed, scheduler {r['scheduler_cpu_s']:.1f} s, "
              f"launcher {r['launcher_cpu_s']:.1f} s")
        st = r.get("stage_cpu") or {}
        if st:
            kinds = sorted({k for v in st.values() for k in v if k != "wall_s"},
                           key=lambda k: -sum(v.get(k, 0.0) for v in st.values()))
            kinds = [k for k in kinds if sum(v.get(k, 0.0) for v in st.values()) >= 0.05]
            print(f"    CPU s by stage ({' / '.join(STAGES)}; wall "
                  f"{' / '.join(format(st[n]['wall_s'], '.1f') for n in STAGES)} s), by process role and thread:")
            for k in kinds:
                print(f"      {k:<20} " + " / ".join(f"{st[n].get(k, 0.0):5.2f}" for n in STAGES))
            ph_agents = sum(v for n in ("LTI", "iterations") for k, v in st[n].items() if k.startswith("agent/"))
            if r.get("radio_rx"):
                print(f"    agents' CPU in the phases {ph_agents:.2f} s for {r['radio_rx']} radio messages received: "
                      f"{ph_agents / r['radio_rx'] * 1e3:.2f} ms per message received (all their work included)")
        for k in ("converged", "virtual_time_ms", "rounds"):
            print(f"    {k:<16} swarm {a.get(k)!s:>14}   sim {b.get(k)!s:>14}")
        pk = lambda s: (s["packets"]["init_total"] + s["packets"]["iteration_total"]) if s else None  # noqa: E731
        print(f"    {'packets':<16} swarm {pk(a)!s:>14}   sim {pk(b)!s:>14}")
        for k in ("rmse_t_m", "rmse_r_deg"):
            print(f"    {k:<16} swarm {a.get(k)!s:>14}   sim {b.get(k)!s:>14}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenarios", nargs="*", type=Path,
                    default=[ROOT / "scenarios" / "quickstart.yaml", ROOT / "scenarios" / "paper-20.yaml"])
    ap.add_argument("--scheme", default=None)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--spawn", action="append", choices=["exec", "fork"], default=None,
                    help="spawn modes to run (repeatable; default both)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the run directories here")
    a = ap.parse_args()
    extra = [x for s in a.sets for x in ("--set", s)]
    with tempfile.TemporaryDirectory() as tmp:
        out = a.keep or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        for sc in a.scenarios:
            ref, rows = bench(sc, a.scheme, extra, out, a.spawn or ["exec", "fork"])
            _print(sc, ref, rows)


if __name__ == "__main__":
    main()
