"""A seeded random fault schedule for a swarm run, and a checker on what the run recorded.

:func:`fault_schedule` draws, from ``uavrel.rng`` only, which faults a run gets and when: UAV
processes SIGKILLed, UAVs frozen (SIGSTOP) for longer than their Zenoh lease and resumed
(SIGCONT), and a loss burst. The link model (``uavrel.net.link``) has one constant
``network.loss``, so a loss burst is realised as a ``network.loss`` override for the whole run
(:func:`scenario_overrides`). Network partitions are not part of the schedule (no driver for a
two-host run applies them yet). Applying the schedule is the caller's job (by PID:
``tests/test_fault_schedule.py``); it records when each fault was applied in
:attr:`Fault.applied_ns` (wall clock, the traces' ``w_ns`` clock).

:func:`check_run` reads the run directory afterwards and returns human-readable violations:

* every radio message sent (a ``sent`` record) is, at every other UAV, either received, or
  dropped with a recorded cause (a ``drop`` record; ``out_of_range`` and ``loss`` must agree
  with the unit-disk graph and with the keyed loss draw), or that receiver had been removed
  (killed by a fault, or traced ``dead`` by the scheduler) by the end of the message's phase,
  or the sender itself was removed by then;
* the verdict is not a false ``converged``: converged only if more than half of the UAVs are
  alive (not killed, not dropped) with an estimate of their own, and every alive UAV stopped by
  the rule, judged from the faults and the agents' own ``final`` records, not from summary.json's
  stop reasons (a fault that hit a UAV after its ``final`` record does not count: the run was over
  for it); a UAV killed before its final record must not be reported alive; with ``exit_code``:
  0 only when converged, and not converged only with a non-zero code;
* no orphans: every PID in processes.json is gone (after the launcher exited).
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from uavrel.rng import rng_for, uniform_for

KINDS = ("kill", "pause", "loss")

#: How long past the lease a paused UAV stays frozen (s), so the scheduler surely drops it.
PAUSE_MARGIN_S = 0.5


@dataclass(frozen=True)
class Fault:
    """One fault. ``at_s``: seconds after the run's start of estimation (the scheduler's
    ``all_ready``); ``uav``: the victim (kill, pause); ``hold_s``: how long a pause lasts;
    ``loss``: the loss probability of a loss burst. ``applied_ns`` / ``resumed_ns``: wall-clock
    times at which the driver applied it (None: not applied, e.g. the run was already over)."""

    kind: str
    at_s: float
    uav: int | None = None
    hold_s: float = 0.0
    loss: float = 0.0
    applied_ns: int | None = None
    resumed_ns: int | None = None
    note: str = field(default="", compare=False)

    def describe(self) -> str:
        if self.kind == "kill":
            return f"SIGKILL UAV {self.uav} at +{self.at_s:.2f} s"
        if self.kind == "pause":
            return f"SIGSTOP UAV {self.uav} at +{self.at_s:.2f} s for {self.hold_s:.2f} s"
        return f"loss {self.loss:.2f} for the whole run"


def fault_schedule(seed: int, n_uavs: int, duration_s: float, lease_ms: int = 1000) -> list[Fault]:
    """The faults of run ``seed``: 1-4 process faults on distinct UAVs (kill or pause past the
    lease, at a uniform time in [0, ``duration_s``)), and with probability 1/2 a loss burst
    (a ``network.loss`` override in [0.05, 0.3] for the whole run). Sorted by time."""
    if n_uavs < 1 or duration_s <= 0:
        raise ValueError("need n_uavs >= 1 and duration_s > 0")
    g = rng_for(seed, "fault_schedule", n_uavs)
    k = int(g.choice([1, 2, 3, 4], p=[0.35, 0.35, 0.2, 0.1]))
    victims = g.choice(range(1, n_uavs + 1), size=min(k, n_uavs), replace=False)
    out: list[Fault] = []
    for v in victims:
        at = round(float(g.uniform(0.0, duration_s)), 3)
        if g.random() < 0.6:
            out.append(Fault("kill", at, uav=int(v)))
        else:
            out.append(Fault("pause", at, uav=int(v), hold_s=lease_ms / 1e3 + PAUSE_MARGIN_S))
    if g.random() < 0.5:
        out.append(Fault("loss", 0.0, loss=round(float(g.uniform(0.05, 0.3)), 3),
                         note="realised as a network.loss override for the whole run"))
    return sorted(out, key=lambda f: (f.at_s, f.kind, f.uav or 0))


def scenario_overrides(faults: list[Fault]) -> list[str]:
    """``--set`` arguments that realise the schedule's loss burst (the link model has no
    time-varying loss)."""
    loss = [f.loss for f in faults if f.kind == "loss"]
    return ["--set", f"network.loss={max(loss)}"] if loss else []


# ---------------------------------------------------------------------------- checker
def _read(path: Path) -> list[dict]:
    from uavrel.trace import read_trace

    return list(read_trace(path)) if path.exists() else []


def our_process_alive(pid: int) -> bool:
    """``pid`` runs (not a zombie) one of our programs (not a stranger that reused the number)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            if f.read().split(") ", 1)[1][0] == "Z":
                return False
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read()
    except (FileNotFoundError, IndexError, ProcessLookupError):
        return False
    return b"agents." in cmd or b"uavrel" in cmd


def check_run(run_dir: Path, faults: list[Fault], exit_code: int | None = None,
              orphans: bool = True) -> list[str]:
    """Violations found in ``run_dir`` given the applied ``faults`` (see the module docstring);
    empty when the run is consistent. ``orphans=False`` skips the process check (a copied run)."""
    from uavrel.scenario import load_scenario
    from uavrel.sim import CONVERGED_STOPS, ESTIMATED_STOPS, quorum_needed
    from uavrel.world.truth import World

    run = Path(run_dir)
    out: list[str] = []
    sc = load_scenario(run / "scenario.yaml")
    n = sc.n_uavs
    ids = range(1, n + 1)
    comm = World(sc).comm_neighbours(0)
    loss_p = sc.network.loss
    sched = _read(run / "trace" / "scheduler.jsonl")
    agent = {i: _read(run / "trace" / f"uav-{i:03d}.jsonl") for i in ids}

    phase_end = {e["phase"]: e["w_ns"] for e in sched if e.get("ev") == "phase"}
    # when each UAV was removed: killed by a fault, frozen by one and then dropped, traced dead
    removed_ns: dict[int, int] = {}
    removed_phase: dict[int, int] = {}
    finals = {i: next((e for e in reversed(evs) if e.get("ev") == "final"), None) for i, evs in agent.items()}

    def before_final(f: Fault) -> bool:
        """The fault hit the UAV before it wrote its final record (after it, the run was over for it)."""
        fin = finals.get(f.uav)
        return f.applied_ns is not None and (fin is None or f.applied_ns < fin["w_ns"])

    killed = {f.uav for f in faults if f.kind == "kill" and before_final(f)}
    for e in sched:
        if e.get("ev") == "dead":
            removed_ns.setdefault(e["uav"], e["w_ns"])
            if e.get("phase") is not None:
                removed_phase.setdefault(e["uav"], e["phase"])
    for f in faults:
        if f.uav is None or not before_final(f):
            continue
        if f.kind == "kill" or (f.kind == "pause" and f.uav in removed_ns):
            removed_ns[f.uav] = min(removed_ns.get(f.uav, f.applied_ns), f.applied_ns)

    def gone_by(uav: int, phase: int) -> bool:
        if removed_phase.get(uav, phase + 1) <= phase:
            return True
        t = removed_ns.get(uav)
        end = phase_end.get(phase)
        return t is not None and (end is None or t <= end)

    # 1. every message accounted for at every receiver
    outcome: dict[tuple[int, int, int], list[str]] = defaultdict(list)
    for j, evs in agent.items():
        for e in evs:
            if e.get("ev") in ("recv", "drop") and "src" in e and "seq" in e:
                outcome[(j, e["src"], e["seq"])].append("ok" if e["ev"] == "recv" else str(e.get("cause")))
    for i, evs in agent.items():
        for e in evs:
            if e.get("ev") != "sent":
                continue
            ph, seq = e["phase"], e["seq"]
            for j in ids:
                if j == i:
                    continue
                got = outcome.get((j, i, seq))
                what = f"UAV {i}'s {e.get('type')} #{seq} (phase {ph}) at UAV {j}"
                if not got:
                    if gone_by(j, ph) or gone_by(i, ph):
                        continue
                    out.append(f"unexplained loss: {what}: no recv and no drop record, and both were alive")
                    continue
                first = got[0]
                in_range = j in comm[i]
                drawn = loss_p > 0 and uniform_for(sc.seed, "loss", ph, i, j) < loss_p
                if first == "ok":
                    if not in_range:
                        out.append(f"false delivery: {what}: received though out of range")
                    elif drawn:
                        out.append(f"false delivery: {what}: received though the keyed loss draw lost it")
                elif first == "out_of_range" and in_range:
                    out.append(f"wrong cause: {what}: dropped out_of_range but in range")
                elif first == "loss" and not (in_range and drawn):
                    out.append(f"wrong cause: {what}: dropped as loss but the keyed draw delivers it")
                # any other recorded cause (transport, collision, stale, ...) explains the loss

    # 2. no false converged
    summary_path = run / "summary.json"
    if not summary_path.exists():
        out.append("no summary.json")
        s: dict = {}
    else:
        s = json.loads(summary_path.read_text())
    lost = set(killed) | set(removed_ns)
    alive = [i for i in ids if i not in lost]
    est = [i for i in alive if finals[i] is not None and finals[i].get("stop_reason") in ESTIMATED_STOPS]
    by_rule = all(finals[i] is not None and finals[i].get("stop_reason") in CONVERGED_STOPS for i in alive)
    need = quorum_needed(n)
    if s.get("converged"):
        if len(est) < need:
            out.append(f"false converged: {len(est)} of {n} UAVs alive with an estimate, {need} needed "
                       f"(killed {sorted(killed)}, dropped {sorted(set(removed_ns) - killed)})")
        elif not by_rule:
            out.append("false converged: alive UAVs not stopped by the rule: "
                       + str({i: (finals[i] or {}).get("stop_reason") for i in alive}))
    for u in sorted(killed):
        r = (s.get("stop_reasons") or {}).get(str(u))
        if s and r not in ("died", "dropped", "no_final_record"):
            out.append(f"UAV {u} was SIGKILLed but the summary reports it {r!r}")
    # exit 0 only when converged; a converged run may still exit 3 when a process failed after
    # its final record (a kill that came after the run's stop)
    if exit_code is not None and s and (exit_code == 0) != bool(s.get("converged")) \
            and not (exit_code == 3 and s.get("converged")):
        out.append(f"exit code {exit_code} but converged={s.get('converged')}")

    # 3. no orphans
    if orphans:
        try:
            procs = json.loads((run / "processes.json").read_text())
            for name, pid in sorted(procs.get("pids", {}).items()):
                if our_process_alive(int(pid)):
                    out.append(f"orphan: {name} (pid {pid}) still runs after the launcher exited")
        except (FileNotFoundError, ValueError):
            out.append("no readable processes.json")
    return out


def loss_stats(run_dir: Path) -> dict[str, int]:
    """Drop records by cause over the run's agent traces (for a report)."""
    out: dict[str, int] = defaultdict(int)
    for p in sorted((Path(run_dir) / "trace").glob("uav-*.jsonl")):
        for e in _read(p):
            if e.get("ev") == "drop":
                out[str(e.get("cause"))] += 1
    return dict(out)
