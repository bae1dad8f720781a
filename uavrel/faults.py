"""A seeded random fault schedule for a swarm run, and a checker on what the run recorded.

:func:`fault_schedule` draws, from ``uavrel.rng`` only, which faults a run gets and when: UAV
processes SIGKILLed, UAVs frozen (SIGSTOP) for longer than their Zenoh lease and resumed
(SIGCONT), a loss burst, and, for a run over two hosts (``far``: the UAVs of the second host),
network partitions between the hosts. The link model (``uavrel.net.link``) has one constant
``network.loss``, so a loss burst is realised as a ``network.loss`` override for the whole run
(:func:`scenario_overrides`). A partition cuts the second host off for ``hold_s``: some holds
are shorter than the lease (the link survives; what was sent across arrives late), some longer
(the second host's router gives up its link to the scheduler's, and the scheduler traces the far
UAVs ``dead`` once the link is back; docs/RUNTIME.md, "Partitions between two hosts"). Applying the schedule is the caller's job (by PID, and a partition by taking the
link between the hosts down and up: ``tests/test_fault_schedule.py``,
``tests/test_fault_partition.py``); it records when each fault was applied in
:attr:`Fault.applied_ns` and, for a pause or a partition, when it ended in
:attr:`Fault.resumed_ns` (wall clock, the traces' ``w_ns`` clock).

:func:`check_run` reads the run directory afterwards and returns human-readable violations:

* every radio message sent (a ``sent`` record) is, at every other UAV, either received, or
  dropped with a recorded cause (a ``drop`` record; ``out_of_range`` and ``loss`` must agree
  with the unit-disk graph and with the keyed loss draw), or that receiver had been removed
  (killed by a fault, or traced ``dead`` by the scheduler) by the end of the message's phase,
  or the sender itself was removed by then. A partition excuses nothing by itself: a message
  sent across it is delivered late (the link survived), dropped with a recorded cause
  (``transport``, ``stale``, ``collision``, ...) or lost with the far side, which the scheduler
  must then have traced ``dead``;
* the verdict is not a false ``converged``: converged only if more than half of the UAVs are
  alive (not killed, not dropped, not cut off by a partition before their final record) with an
  estimate of their own, and every alive UAV stopped by the rule, judged from the faults and the
  agents' own ``final`` records, not from summary.json's stop reasons (a fault that hit a UAV
  after its ``final`` record does not count: the run was over for it); a UAV killed before its
  final record, traced ``dead``, or cut off without a final record must not be reported alive;
  with ``exit_code``: 0 only when converged, and not converged only with a non-zero code;
* no orphans: every PID in processes.json, and every PID the caller started itself (``pids``:
  the second host's router and agents), is gone.

:func:`partition_outcomes` says, per applied partition, what it did (far side kept or dropped,
which phases waited for it, what was sent across it and what became of it), and :func:`ghosts`
which dropped UAVs followed the run to its stop, for a report.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from uavrel.rng import rng_for, uniform_for

KINDS = ("kill", "pause", "loss", "partition")

#: How long past the lease a paused UAV stays frozen (s), so the scheduler surely drops it.
PAUSE_MARGIN_S = 0.5
#: A short partition lasts this fraction of the lease (the link between the hosts survives it).
SHORT_PARTITION = (0.1, 0.4)
#: A long partition lasts the lease plus this many seconds (the link surely times out).
LONG_PARTITION_MARGIN_S = (0.5, 2.0)


@dataclass(frozen=True)
class Fault:
    """One fault. ``at_s``: seconds after the run's start of estimation (the scheduler's
    ``all_ready``); ``uav``: the victim (kill, pause); ``hold_s``: how long a pause or a partition
    lasts; ``loss``: the loss probability of a loss burst; ``far``: the UAVs a partition cuts off
    from the scheduler's host. ``applied_ns`` / ``resumed_ns``: wall-clock times at which the
    driver applied it and ended it (None: not applied, e.g. the run was already over)."""

    kind: str
    at_s: float
    uav: int | None = None
    hold_s: float = 0.0
    loss: float = 0.0
    far: tuple[int, ...] = ()
    applied_ns: int | None = None
    resumed_ns: int | None = None
    note: str = field(default="", compare=False)

    def describe(self) -> str:
        if self.kind == "kill":
            return f"SIGKILL UAV {self.uav} at +{self.at_s:.2f} s"
        if self.kind == "pause":
            return f"SIGSTOP UAV {self.uav} at +{self.at_s:.2f} s for {self.hold_s:.2f} s"
        if self.kind == "partition":
            return (f"partition UAVs {','.join(map(str, self.far))} off at +{self.at_s:.2f} s "
                    f"for {self.hold_s:.2f} s")
        return f"loss {self.loss:.2f} for the whole run"


def fault_schedule(seed: int, n_uavs: int, duration_s: float, lease_ms: int = 1000,
                   far: Sequence[int] = ()) -> list[Fault]:
    """The faults of run ``seed``: 1-4 process faults on distinct UAVs (kill or pause past the
    lease, at a uniform time in [0, ``duration_s``)), and with probability 1/2 a loss burst
    (a ``network.loss`` override in [0.05, 0.3] for the whole run). With ``far`` (the UAVs of a
    second host) also 1 or 2 partitions of that host, one after the other, the first at a uniform
    time in [0, ``duration_s``), the next up to ``duration_s`` after the previous one healed; each
    held, with probability 1/2, for :data:`SHORT_PARTITION` of the lease or for the lease plus
    :data:`LONG_PARTITION_MARGIN_S`. The partitions come from a stream of their own, so a seed's
    process faults and loss burst are the same with and without ``far``. Sorted by time."""
    if n_uavs < 1 or duration_s <= 0:
        raise ValueError("need n_uavs >= 1 and duration_s > 0")
    far = tuple(sorted(int(u) for u in far))
    if any(not 1 <= u <= n_uavs for u in far) or len(set(far)) != len(far):
        raise ValueError(f"far side {far}: distinct UAV ids in 1..{n_uavs}")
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
    if far:
        p = rng_for(seed, "fault_partition", n_uavs, *far)
        at = float(p.uniform(0.0, duration_s))
        for _ in range(int(p.choice([1, 2]))):
            if p.random() < 0.5:
                hold, note = float(p.uniform(*SHORT_PARTITION)) * lease_ms / 1e3, "shorter than the lease"
            else:
                hold, note = lease_ms / 1e3 + float(p.uniform(*LONG_PARTITION_MARGIN_S)), "longer than the lease"
            out.append(Fault("partition", round(at, 3), hold_s=round(hold, 3), far=far, note=note))
            at += hold + float(p.uniform(0.0, duration_s))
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


def _partitions(faults: list[Fault]) -> list[Fault]:
    return [f for f in faults if f.kind == "partition" and f.applied_ns is not None]


def _across(f: Fault, a: int, b: int) -> bool:
    return (a in f.far) != (b in f.far)


def _during(f: Fault, t_ns: int) -> bool:
    """``t_ns`` falls in the partition (until it healed; an unhealed one lasts to the end)."""
    return f.applied_ns is not None and f.applied_ns <= t_ns and (f.resumed_ns is None or t_ns <= f.resumed_ns)


def check_run(run_dir: Path, faults: list[Fault], exit_code: int | None = None,
              orphans: bool = True, pids: dict[str, int] | None = None) -> list[str]:
    """Violations found in ``run_dir`` given the applied ``faults`` (see the module docstring);
    empty when the run is consistent. ``orphans=False`` skips the process check (a copied run);
    ``pids``: processes of the run started outside the launcher (another host's router and
    agents), which must be gone as well."""
    from uavrel.scenario import load_scenario
    from uavrel.verdict import CONVERGED_STOPS, ESTIMATED_STOPS, LOST_STOPS, quorum_needed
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
    parts = _partitions(faults)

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
    traced_dead = set(removed_ns)
    for f in faults:
        if f.uav is None or not before_final(f):
            continue
        if f.kind == "kill" or (f.kind == "pause" and f.uav in removed_ns):
            removed_ns[f.uav] = min(removed_ns.get(f.uav, f.applied_ns), f.applied_ns)
    # a far UAV that never wrote its final record after a partition cut it off (it missed the
    # scheduler's stop, say): lost to that fault, like a killed one
    cut_off = {u for f in parts for u in f.far if finals[u] is None}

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
                    across = [f for f in parts if _across(f, i, j) and _during(f, e["w_ns"])]
                    where = f", sent across the partition at +{across[0].at_s:.2f} s" if across else ""
                    out.append(f"unexplained loss: {what}: no recv and no drop record, and both were alive{where}")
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
    lost = set(killed) | set(removed_ns) | cut_off
    alive = [i for i in ids if i not in lost]
    est = [i for i in alive if finals[i] is not None and finals[i].get("stop_reason") in ESTIMATED_STOPS]
    by_rule = all(finals[i] is not None and finals[i].get("stop_reason") in CONVERGED_STOPS for i in alive)
    need = quorum_needed(n)
    if s.get("converged"):
        if len(est) < need:
            out.append(f"false converged: {len(est)} of {n} UAVs alive with an estimate, {need} needed "
                       f"(killed {sorted(killed)}, dropped {sorted(set(removed_ns) - killed)}, "
                       f"cut off {sorted(cut_off - set(removed_ns))})")
        elif not by_rule:
            out.append("false converged: alive UAVs not stopped by the rule: "
                       + str({i: (finals[i] or {}).get("stop_reason") for i in alive}))
    reported = s.get("stop_reasons") or {}
    for u, how in ([(u, "was SIGKILLed") for u in sorted(killed)]
                   + [(u, "was traced dead by the scheduler") for u in sorted(traced_dead - killed)]
                   + [(u, "was cut off by a partition with no final record")
                      for u in sorted(cut_off - killed - traced_dead)]):
        r = reported.get(str(u))
        if s and r not in LOST_STOPS:
            out.append(f"UAV {u} {how} but the summary reports it {r!r}")
    # exit 0 only when converged; a converged run may still exit 3 when a process failed after
    # its final record (a kill that came after the run's stop)
    if exit_code is not None and s and (exit_code == 0) != bool(s.get("converged")) \
            and not (exit_code == 3 and s.get("converged")):
        out.append(f"exit code {exit_code} but converged={s.get('converged')}")

    # 3. no orphans
    if orphans:
        try:
            procs = json.loads((run / "processes.json").read_text()).get("pids", {})
        except (FileNotFoundError, ValueError):
            out.append("no readable processes.json")
            procs = {}
        for name, pid in sorted({**procs, **(pids or {})}.items()):
            if our_process_alive(int(pid)):
                out.append(f"orphan: {name} (pid {pid}) still runs after the launcher exited")
    return out


def partition_outcomes(run_dir: Path, faults: list[Fault]) -> list[dict]:
    """What each applied partition did, for a report:

    * ``dropped``: the far UAVs the scheduler traced ``dead`` from the partition's start until the
      next one's, leaving out a UAV that a kill or pause had hit before (the scheduler sees a lost
      link only once it is back: after a long partition followed within a second by another, the
      far side's drop shows on the second);
    * ``waited``: the phases in progress while it held, as ``[phase, wall_ms]``; one that ended
      after the heal waited for what the far side sent across (delivered late);
    * ``outcome``: "far side dropped", "delayed, far side kept" (a phase finished after the heal
      with the far side still in) or "no phase waited" (none in progress, or none waited for it);
    * ``ctrl_late``: control messages (``begun``, ``report``) the far UAVs it kept sent while it
      held, of phases the scheduler finished after the heal (so they arrived late, and counted);
    * the radio messages sent across it while it held, per (message, receiver): ``sent_across``,
      ``received``, ``late`` (received after the heal), ``drops`` by recorded cause,
      ``lost_with_removed`` (no record: :func:`check_run` accepts that only with the sender or
      the receiver removed)."""
    run = Path(run_dir)
    sched = _read(run / "trace" / "scheduler.jsonl")
    phases = [e for e in sched if e.get("ev") == "phase"]
    agents = {int(p.stem.split("-")[1]): _read(p) for p in sorted((run / "trace").glob("uav-*.jsonl"))}
    rec: dict[tuple[int, int, int], dict] = {}
    for j, evs in agents.items():
        for e in evs:
            if e.get("ev") in ("recv", "drop") and "src" in e and "seq" in e:
                rec.setdefault((j, e["src"], e["seq"]), e)
    hit = [f for f in faults if f.kind in ("kill", "pause") and f.applied_ns is not None]
    parts = sorted(_partitions(faults), key=lambda f: f.applied_ns)
    res = []
    for k, f in enumerate(parts):
        until = parts[k + 1].applied_ns if k + 1 < len(parts) else None
        healed = f.resumed_ns if f.resumed_ns is not None else f.applied_ns
        dead = sorted({e["uav"] for e in sched if e.get("ev") == "dead" and e["uav"] in f.far
                       and f.applied_ns <= e["w_ns"] and (until is None or e["w_ns"] < until)
                       and not any(h.uav == e["uav"] and h.applied_ns <= e["w_ns"] for h in hit)})
        waited = [[e["phase"], round(e.get("wall_ms", 0.0), 1)] for e in phases
                  if e["w_ns"] >= f.applied_ns and e["w_ns"] - e.get("wall_ms", 0.0) * 1e6 <= healed]
        late_phase = any(e["w_ns"] > healed and e["w_ns"] - e.get("wall_ms", 0.0) * 1e6 <= healed for e in phases
                         if e["w_ns"] >= f.applied_ns)
        row = {"at_s": f.at_s, "hold_s": f.hold_s, "far": list(f.far), "dropped": dead, "waited": waited,
               "outcome": "far side dropped" if dead else "delayed, far side kept" if late_phase
               else "no phase waited",
               "ctrl_late": 0, "sent_across": 0, "received": 0, "late": 0, "drops": defaultdict(int),
               "lost_with_removed": 0}
        ends = {e["phase"]: e["w_ns"] for e in phases}
        for u in set(f.far) - set(dead):
            row["ctrl_late"] += sum(1 for e in agents.get(u, []) if e.get("ev") == "ctrl" and e.get("dir") == "tx"
                                    and e.get("op") in ("begun", "report") and _during(f, e["w_ns"])
                                    and ends.get(e.get("phase"), 0) > healed)
        for i, evs in agents.items():
            for e in evs:
                if e.get("ev") != "sent" or not _during(f, e["w_ns"]):
                    continue
                for j in agents:
                    if not _across(f, i, j):
                        continue
                    row["sent_across"] += 1
                    r = rec.get((j, i, e["seq"]))
                    if r is None:
                        row["lost_with_removed"] += 1
                    elif r["ev"] == "recv":
                        row["received"] += 1
                        row["late"] += int(r["w_ns"] > healed)
                    else:
                        row["drops"][str(r.get("cause"))] += 1
        row["drops"] = dict(row["drops"])
        res.append(row)
    return res


def ghosts(run_dir: Path) -> list[int]:
    """UAVs the scheduler traced ``dead`` that wrote a ``final`` record after it: they followed the
    run to its stop instead of exiting at their (repeated) ``drop`` (docs/RUNTIME.md, "Failures"),
    for a report."""
    run = Path(run_dir)
    dead: dict[int, int] = {}
    for e in _read(run / "trace" / "scheduler.jsonl"):
        if e.get("ev") == "dead":
            dead.setdefault(e["uav"], e["w_ns"])
    return sorted(u for u, t in dead.items()
                  if any(e.get("ev") == "final" and e["w_ns"] > t for e in _read(run / "trace" / f"uav-{u:03d}.jsonl")))


def loss_stats(run_dir: Path) -> dict[str, int]:
    """Drop records by cause over the run's agent traces (for a report)."""
    out: dict[str, int] = defaultdict(int)
    for p in sorted((Path(run_dir) / "trace").glob("uav-*.jsonl")):
        for e in _read(p):
            if e.get("ev") == "drop":
                out[str(e.get("cause"))] += 1
    return dict(out)


def violation_kind(v: str) -> str:
    """The count a violation of :func:`check_run` goes to: ``false_converged``,
    ``unexplained_losses``, ``orphans`` or ``other``."""
    return ("false_converged" if v.startswith("false converged") else
            "unexplained_losses" if v.startswith("unexplained loss") else
            "orphans" if v.startswith("orphan") else "other")
