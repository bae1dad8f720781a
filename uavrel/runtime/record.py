"""The run record: what a run produced, built from its trace records by one function.

Both executors record the same trace records (the agent's and the scheduler's, written by the
same classes); :func:`run_record` turns them into the :class:`RunRecord` the summary is built
from, so a drop, a state or a stop reason counts the same way in ``uavrel sim`` and
``uavrel swarm up``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from uavrel.graph.solver import LMResult
from uavrel.lie import Pose
from uavrel.scenario import Scenario
from uavrel.schemes.schedule import LTI_KINDS
from uavrel.verdict import verdict


@dataclass
class RunRecord:
    """Everything a run produced, for the summary and the run directory."""

    scheme: str
    model: str
    events: list[dict] = field(default_factory=list)
    states: dict[int, Pose] = field(default_factory=dict)
    lti_states: dict[int, Pose] = field(default_factory=dict)
    layers: dict[int, int] = field(default_factory=dict)
    init_methods: dict[int, str] = field(default_factory=dict)
    guesses: set[int] = field(default_factory=set)      # LTI's last-resort guesses (not estimated)
    edges: dict[str, float] = field(default_factory=dict)
    virtual_ms: float = 0.0
    lti_virtual_ms: float = 0.0
    wall_s: float = 0.0
    converged: bool = False
    verdict: str = ""                                   # why not converged (sim.verdict), one line
    stop_reasons: dict[int, str] = field(default_factory=dict)
    centralized: LMResult | None = None
    sync: list[dict] = field(default_factory=list)      # the root's sync-cycle decisions
    # every trace record by process name, when the records are in memory (uavrel sim: its
    # MemoryTraces, which its run directory's trace files are written from; a swarm's processes
    # wrote theirs)
    traces: dict[str, Iterable[dict]] = field(default_factory=dict)
    # online periods (motion.periods, schemes/online.py): the phase index each period starts at
    # (period 0 at phase 1), and how each UAV's estimator ended each period (its ``period_end``
    # records; the last period's are its ``final`` records)
    period_starts: list[int] = field(default_factory=lambda: [1])
    period_ends: dict[int, dict[int, dict]] = field(default_factory=dict)


#: The drop cause of a radio message heard from beyond the link model's range.
OUT_OF_RANGE = "out_of_range"


def out_of_range_counts(uav: int, evs: Iterable[dict]) -> list[dict]:
    """``uav``'s out-of-range drops as one record per phase with their ``count``.

    Every UAV hears every other's radio messages and drops those from beyond its range, so these
    records grow with the square of the swarm (1.5 million at 500 UAVs, most of its trace); the
    summary needs only their number by cause and phase (:func:`uavrel.summary.drops_by_cause`,
    the periods' filter by phase), so the run record keeps that instead of each record."""
    counts: dict[object, int] = {}
    for e in evs:
        if e["ev"] == "drop" and e.get("cause") == OUT_OF_RANGE:
            ph = e.get("phase")
            counts[ph] = counts.get(ph, 0) + 1
    return [{"ev": "drop", "uav": uav, "phase": ph, "cause": OUT_OF_RANGE, "count": k} for ph, k in counts.items()]


def run_record(scenario: Scenario, sched: list[dict], uavs: Mapping[int, Iterable[dict]], wall_s: float,
               alive_at_end: set[int] | frozenset[int] = frozenset()) -> tuple[RunRecord, dict]:
    """The run record from the scheduler's trace records ``sched`` and each UAV's ``uavs[i]``
    (plus the swarm's extras: dead UAVs, drops by cause, control counts); ``alive_at_end``: UAVs
    whose process the launcher had to stop after the run (so not crashed)."""
    rec = RunRecord(scenario.estimation.scheme, scenario.estimation.model)
    stop = next((e for e in sched if e["ev"] == "stop"), {})
    dead = sorted({e["uav"] for e in sched if e["ev"] == "dead"})
    dead_cause: dict[int, tuple[str, int]] = {}
    for e in sched:
        if e["ev"] == "dead":
            dead_cause.setdefault(e["uav"], (str(e.get("cause")), int(e.get("w_ns", 0))))
    rec.events = [e for e in sched if e["ev"] == "phase"]
    rec.period_starts = [1] + [int(e["phase"]) for e in sched if e["ev"] == "period"]
    edges_sum: dict[str, float] = {"distance": 0.0, "detection": 0.0, "common_view": 0.0}
    n_edges = 0
    drops: dict[str, int] = {}
    finals = {}
    for i in range(1, scenario.n_uavs + 1):
        evs = list(uavs.get(i, ()))      # one pass of decoding (a MemoryTrace decodes as it is read)
        rec.events += [e for e in evs if e["ev"] in ("sent", "recv", "state")
                       or (e["ev"] == "drop" and e.get("cause") != OUT_OF_RANGE)]
        rec.events += out_of_range_counts(i, evs)
        for e in evs:
            if e["ev"] in ("period_end", "final"):
                rec.period_ends.setdefault(int(e.get("period", 0)), {})[i] = e
        for e in evs:
            if e["ev"] == "state" and e["kind"] in LTI_KINDS:     # superseded by the final record's
                rec.lti_states[i] = Pose.from_dict(e)
        fin = next((e for e in reversed(evs) if e["ev"] == "final"), None)
        if fin is None or i in dead:
            # removed from the schedule: "dropped" when the scheduler dropped it for silence, or the
            # process lived on after its drop (a UAV frozen past its lease that came back: it traced
            # on, was told, or the launcher had to stop it), else "died" (crashed)
            if i in dead:
                cause, t_dead = dead_cause[i]
                lived_on = any(e.get("w_ns", 0) > t_dead for e in evs) or i in alive_at_end
                rec.stop_reasons[i] = "dropped" if cause != "died" or lived_on else "died"
            else:
                rec.stop_reasons[i] = "no_final_record"
            last = next((e for e in reversed(evs) if e["ev"] == "state"), None)
            if last is not None:
                rec.states[i] = Pose.from_dict(last)
            continue
        finals[i] = fin
        if fin.get("lti_pose") is not None:
            rec.lti_states[i] = Pose.from_dict(fin["lti_pose"])
        if fin["pose"] is not None:
            rec.states[i] = Pose.from_dict(fin["pose"])
        if fin["layer"] is not None:
            rec.layers[i] = fin["layer"]
        if fin["init_method"]:
            rec.init_methods[i] = fin["init_method"]
        rec.stop_reasons[i] = fin["stop_reason"]
        if fin["stop_reason"] == "lti_guess":
            rec.guesses.add(i)
        rec.sync = fin.get("sync") or rec.sync      # the root's sync-cycle decisions (schemes/sync.py)
        if fin["edges"] is not None:        # None: no local graph (mean over the UAVs that have one)
            for k, v in fin["edges"].items():
                edges_sum[k] = edges_sum.get(k, 0.0) + v
            n_edges += 1
        for k, v in fin["drops"].items():
            drops[k] = drops.get(k, 0) + v
    rec.edges = {k: v / max(n_edges, 1) for k, v in edges_sum.items()}
    rec.virtual_ms = float(stop.get("virtual_ms", 0.0))
    rec.lti_virtual_ms = float(stop.get("lti_virtual_ms", 0.0))
    rec.wall_s = wall_s
    # the quorum rule (uavrel.verdict); and the scheduler must have stopped the run
    rec.converged, rec.verdict = verdict(rec.stop_reasons, scenario.n_uavs)
    if not stop:
        rec.converged, rec.verdict = False, "the scheduler did not stop the run"
    extra = {"dead": dead, "agent_drops": drops, "phases": stop.get("phases"),
             "ctrl_counts": stop.get("counts", {}), "run_wall_s": stop.get("run_wall_s")}
    return rec, extra
