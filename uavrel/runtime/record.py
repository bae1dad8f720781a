"""The run record: what a run produced, built from its trace records by one function.

Both executors record the same trace records (the agent's and the scheduler's, written by the
same classes); :func:`run_record` turns them into the :class:`RunRecord` the summary is built
from, so a drop, a state or a stop reason counts the same way in ``uavrel sim`` and
``uavrel swarm up``.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Protocol

from uavrel.graph.solver import LMResult
from uavrel.lie import Pose
from uavrel.scenario import Scenario
from uavrel.schemes.schedule import LTI_KINDS
from uavrel.verdict import verdict


class EventSink(Protocol):
    """Where :func:`run_record` puts the records the summary reads: a list, or anything that
    takes records one at a time and gives them back, in order, each time it is iterated."""

    def append(self, rec: dict) -> None: ...
    def extend(self, recs: Iterable[dict]) -> None: ...
    def __iter__(self) -> Iterator[dict]: ...
    def __len__(self) -> int: ...


@dataclass
class RunRecord:
    """Everything a run produced, for the summary and the run directory."""

    scheme: str
    model: str
    # the records the summary reads (phases, packets sent, received and dropped, states), in the
    # order run_record reads them: a list, or (uavrel sim) a spooled JSONL file iterated anew
    events: EventSink = field(default_factory=list)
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
    #: ASAPP's constant step times the UAV's Lipschitz bound, for the UAVs where it exceeds 1
    step_ratios: dict[int, float] = field(default_factory=dict)
    centralized: LMResult | None = None
    sync: list[dict] = field(default_factory=list)      # the root's sync-cycle decisions
    # every trace record by process name, when the executor holds them (uavrel sim: its spooled
    # traces, which become its run directory's trace files; a swarm's processes wrote theirs)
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
    u = _UavPass(uav, None)
    u.feed(evs, lambda e: None)
    return u.counts()


class _UavPass:
    """What the run record needs of one UAV's records, gathered in one pass over them (its
    records are decoded one at a time and only the packet and state records are passed on)."""

    def __init__(self, uav: int, t_dead: int | None) -> None:
        self.uav = uav
        self.t_dead = t_dead
        self.out_of_range: dict[object, int] = {}
        self.period_ends: dict[int, dict] = {}
        self.lti_state: dict | None = None
        self.last_state: dict | None = None
        self.final: dict | None = None
        self.lived_on = False

    def feed(self, evs: Iterable[dict], keep) -> None:
        for e in evs:
            ev = e["ev"]
            if ev in ("sent", "recv", "state") or (ev == "drop" and e.get("cause") != OUT_OF_RANGE):
                keep(e)
            if ev == "drop" and e.get("cause") == OUT_OF_RANGE:
                ph = e.get("phase")
                self.out_of_range[ph] = self.out_of_range.get(ph, 0) + 1
            elif ev in ("period_end", "final"):
                self.period_ends[int(e.get("period", 0))] = e
                if ev == "final":
                    self.final = e
            elif ev == "state":
                self.last_state = e
                if e["kind"] in LTI_KINDS:          # superseded by the final record's
                    self.lti_state = e
            if self.t_dead is not None and e.get("w_ns", 0) > self.t_dead:
                self.lived_on = True

    def counts(self) -> list[dict]:
        """The out-of-range drops counted per phase (:func:`out_of_range_counts`), in the order
        of their phases' first drop."""
        return [{"ev": "drop", "uav": self.uav, "phase": ph, "cause": OUT_OF_RANGE, "count": k}
                for ph, k in self.out_of_range.items()]


def run_record(scenario: Scenario, sched: Iterable[dict], uavs: Mapping[int, Iterable[dict]], wall_s: float,
               alive_at_end: set[int] | frozenset[int] = frozenset(),
               events: EventSink | None = None) -> tuple[RunRecord, dict]:
    """The run record from the scheduler's trace records ``sched`` and each UAV's ``uavs[i]``
    (plus the swarm's extras: dead UAVs, drops by cause, control counts); ``alive_at_end``: UAVs
    whose process the launcher had to stop after the run (so not crashed).

    Each of ``sched`` and ``uavs[i]`` is read once, in order, one record at a time, and only what
    the record needs is kept (the states, the final and period-end records, drop counts), so a
    reader that decodes its records as it goes (a trace file, a spooled trace) holds one at a
    time. The records the summary counts (phases, packets, states) go to ``events`` (by default a
    list; a :class:`EventSink` such as a spooled JSONL file keeps them out of memory), which
    becomes :attr:`RunRecord.events`."""
    rec = RunRecord(scenario.estimation.scheme, scenario.estimation.model)
    kept: EventSink = [] if events is None else events
    stop: dict = {}
    dead_cause: dict[int, tuple[str, int]] = {}
    for e in sched:
        ev = e["ev"]
        if ev == "stop" and not stop:
            stop = e
        elif ev == "dead":
            dead_cause.setdefault(e["uav"], (str(e.get("cause")), int(e.get("w_ns", 0))))
        elif ev == "phase":
            kept.append(e)
        elif ev == "period":
            rec.period_starts.append(int(e["phase"]))
    dead = sorted(dead_cause)
    edges_sum: dict[str, float] = {"distance": 0.0, "detection": 0.0, "common_view": 0.0}
    n_edges = 0
    drops: dict[str, int] = {}
    for i in range(1, scenario.n_uavs + 1):
        u = _UavPass(i, dead_cause[i][1] if i in dead_cause else None)
        u.feed(uavs.get(i, ()), kept.append)
        kept.extend(u.counts())
        for p, e in u.period_ends.items():
            rec.period_ends.setdefault(p, {})[i] = e
        if u.lti_state is not None:
            rec.lti_states[i] = Pose.from_dict(u.lti_state)
        fin = u.final
        if fin is None or i in dead_cause:
            # removed from the schedule: "dropped" when the scheduler dropped it for silence, or the
            # process lived on after its drop (a UAV frozen past its lease that came back: it traced
            # on, was told, or the launcher had to stop it), else "died" (crashed)
            if i in dead_cause:
                cause = dead_cause[i][0]
                lived_on = u.lived_on or i in alive_at_end
                rec.stop_reasons[i] = "dropped" if cause != "died" or lived_on else "died"
            else:
                rec.stop_reasons[i] = "no_final_record"
            if u.last_state is not None:
                rec.states[i] = Pose.from_dict(u.last_state)
            continue
        if fin.get("lti_pose") is not None:
            rec.lti_states[i] = Pose.from_dict(fin["lti_pose"])
        if fin["pose"] is not None:
            rec.states[i] = Pose.from_dict(fin["pose"])
        if fin["layer"] is not None:
            rec.layers[i] = fin["layer"]
        if fin["init_method"]:
            rec.init_methods[i] = fin["init_method"]
        rec.stop_reasons[i] = fin["stop_reason"]
        if fin.get("asapp_step_ratio") is not None:
            rec.step_ratios[i] = float(fin["asapp_step_ratio"])
        if fin["stop_reason"] == "lti_guess":
            rec.guesses.add(i)
        rec.sync = fin.get("sync") or rec.sync      # the root's sync-cycle decisions (schemes/sync.py)
        if fin["edges"] is not None:        # None: no local graph (mean over the UAVs that have one)
            for k, v in fin["edges"].items():
                edges_sum[k] = edges_sum.get(k, 0.0) + v
            n_edges += 1
        for k, v in fin["drops"].items():
            drops[k] = drops.get(k, 0) + v
    rec.events = kept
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
