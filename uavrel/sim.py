"""The in-process executor: the swarm's own agents and scheduler, over the in-memory bus.

``uavrel sim`` runs one :class:`~uavrel.runtime.scheduler.Scheduler` and one
:class:`~uavrel.runtime.agent.UavAgent` per UAV -- the classes ``uavrel swarm up`` runs in
separate processes over Zenoh -- inside one process on a :class:`~uavrel.net.bus.MemoryHub`.
Every radio and control message goes through the same codec, the same receiver-side link model
and the same trace records; the run record comes from the traces by the same function
(:func:`uavrel.runtime.record.run_record`). What differs is only the transport (a FIFO instead of
sessions) and the clock the processes read (the hub's instead of the wall clock).

The centralized baseline runs LTI the same way (under the parallel schedule) and then solves
every measurement in one problem (:func:`uavrel.schemes.assembly.centralized_solve`).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

from uavrel.clock import wall_time_s
from uavrel.net.bus import MemoryHub
from uavrel.names import SCHEDULER, proc_name
from uavrel.net.keys import Keys
from uavrel.runtime.agent import AgentOptions, UavAgent
from uavrel.runtime.record import RunRecord, run_record
from uavrel.runtime.scheduler import Scheduler
from uavrel.runtime.tracing import JsonlSpool, SpoolDir, SpooledTrace
from uavrel.scenario import Scenario
from uavrel.schemes.assembly import centralized_solve
from uavrel.schemes.variants import with_estimation
from uavrel.schemes.node import Node
from uavrel.schemes.schedule import LTI_KINDS, Phase, Planner
from uavrel.sensors.suite import SensorSuite
from uavrel.workmeter import compute_clock

ProgressFn = Callable[[dict], None]

#: The run id of an in-memory run (its key space; nothing outside the process sees it).
MEMORY_RUN_ID = "sim"


#: Agent trace records :func:`~uavrel.runtime.record.run_record` reads nothing from.
NOT_IN_RECORD = frozenset({"ctrl"})


class _ProgressTrace(SpooledTrace):
    """The scheduler's trace, also feeding the CLI's progress display once per phase."""

    def __init__(self, clock_ns, path, spool: SpoolDir, n: int, progress: ProgressFn | None) -> None:
        super().__init__(clock_ns, path, spool)
        self.n = n
        self.progress = progress

    def write(self, ev: str, **fields) -> None:
        super().write(ev, **fields)
        if ev == "phase" and self.progress is not None:
            self.progress({"phase": fields["phase"], "kind": fields["kind"], "virtual_ms": fields["virtual_ms"],
                           "running": fields["running"], "n": self.n, "round": fields["round"]})


class InProcessExecutor:
    """One run of one scheme: a scheduler and every UAV's agent on one in-memory hub.

    :meth:`run` does everything; :meth:`run_lti`, :meth:`step` and :meth:`run_iterations` let a
    caller stop between phases and look at the nodes (:attr:`nodes`), as the scheduler's loop
    would run them.

    Every process's trace records are spooled to a file as they are written
    (:class:`~uavrel.runtime.tracing.SpooledTrace`, in a temporary folder removed once nothing
    refers to it), and the run record is built from those files one record at a time, its packet
    and state records spooled again (:attr:`RunRecord.events`): the executor's memory does not
    grow with the run's records. The run directory's trace files are these files
    (:func:`uavrel.rundir.write_traces` links or copies them)."""

    def __init__(self, scenario: Scenario, suite: SensorSuite | None = None, scheme: str | None = None,
                 model: str | None = None, progress: ProgressFn | None = None) -> None:
        self.scheme = scheme or scenario.estimation.scheme
        self.s = with_estimation(scenario, scheme=self.scheme, **({} if model is None else {"model": model}))
        self.model = self.s.estimation.model
        self.suite = suite or SensorSuite(scenario)
        self.ids = self.suite.world.ids
        self.hub = MemoryHub()
        clock = self.hub.clock
        keys = Keys(MEMORY_RUN_ID)
        self.spool = SpoolDir()
        self._n_records = itertools.count()
        self.sched_trace = _ProgressTrace(clock.ns, self._trace_path(SCHEDULER), self.spool, len(self.ids), progress)
        sbus = self.hub.bus(SCHEDULER)
        self.sched = Scheduler(self.s, keys, sbus, self.sched_trace, clock=clock, world=self.suite.world,
                               lti_only=self.scheme == "centralized")
        sbus.serve_queries(self.sched._dispatch)
        self.sched.declare()
        self.planner: Planner = self.sched.planner
        self.comm = self.sched.comm          # radio neighbours (the unit-disk graph)
        self.traces: dict[int, SpooledTrace] = {}
        self.agents: dict[int, UavAgent] = {}
        known = (self.sched.scenario_yaml, self.s, self.suite)
        for i in self.ids:
            bus = self.hub.bus(proc_name(i))
            tr = self.traces[i] = SpooledTrace(clock.ns, self._trace_path(proc_name(i)), self.spool)
            a = self.agents[i] = UavAgent(AgentOptions(i, MEMORY_RUN_ID), bus, tr, clock=clock, clock_ns=clock.ns)
            a.start()
            a.join(known)
            bus.attach(a.handle)
            for ev in [*a.early, *bus.inbox]:      # what it heard before it was attached
                a.handle(ev)
            bus.inbox.clear()
        self.sched.begin()
        self.pending: Phase | None = None
        self._record_now: RunRecord | None = RunRecord(self.scheme, self.model)
        self._t0 = wall_time_s()

    def _trace_path(self, name: str):
        return self.spool.path / "trace" / f"{name}.jsonl"

    @property
    def nodes(self) -> dict[int, Node]:
        """Every UAV's estimator of the current period (a ``period`` phase builds new ones)."""
        return {i: a.node for i, a in self.agents.items() if a.node is not None}

    # ------------------------------------------------------------------ phases
    def step(self, phase: Phase) -> None:
        """Run one phase of the planner through the scheduler and every agent."""
        self.sched.run_phase(phase)

    def run_lti(self) -> None:
        """Every LTI phase; the first phase after LTI is kept in :attr:`pending`."""
        self.pending = None
        while self.planner.in_lti:
            phase = self.planner.next_phase()
            if phase is None or phase.kind not in LTI_KINDS:
                self.pending = phase
                break
            self.step(phase)
        # the record is built when asked for (a caller looking between phases); LTI's states now
        self._lti_states = {i: n.pose for i, n in self.nodes.items() if n.pose is not None}
        self._record_now = None

    def run_iterations(self) -> None:
        """From :attr:`pending` until the planner has no next phase; then stop the agents."""
        phase = self.pending
        while phase is not None:
            self.step(phase)
            phase = self.planner.next_phase()
        self.pending = None
        self.finish()

    def finish(self) -> RunRecord:
        """Stop every agent (they write their final records) and build the run record."""
        self.sched.end()
        self.hub.run()
        self._record_now = self._record()
        return self._record_now

    @property
    def record(self) -> RunRecord:
        """The run record as the traces have it now (after :meth:`finish`: the run's)."""
        if self._record_now is None:
            self._record_now = self._record()
            self._record_now.lti_states = dict(self._lti_states)     # no final records yet
        return self._record_now

    def _record(self) -> RunRecord:
        # the traces are read from their files one record at a time, the UAVs' without decoding
        # their control records, which the run record does not read (most of a long run's
        # records); the records the summary reads go to a file of their own
        uavs = {i: t.iter_except(NOT_IN_RECORD) for i, t in self.traces.items()}     # generators: read when run
        events = JsonlSpool(self.spool.path / f"events-{next(self._n_records)}.jsonl", self.spool, temporary=True)
        rec, _ = run_record(self.s, self.sched_trace, uavs, wall_time_s() - self._t0, events=events)
        events.flush()
        rec.traces = {SCHEDULER: self.sched_trace, **{proc_name(i): t for i, t in self.traces.items()}}
        if self.sched_trace.last_ev != "sched_end":
            # between phases (no final records yet): what the nodes hold now
            rec.states = {i: n.pose for i, n in self.nodes.items() if n.pose is not None}
            rec.layers = {i: n.layer for i, n in self.nodes.items() if n.layer is not None}
            rec.init_methods = {i: n.init_method for i, n in self.nodes.items() if n.init_method}
            rec.guesses = {i for i, n in self.nodes.items() if n.guess}
        return rec

    def run(self) -> RunRecord:
        self.run_lti()
        if self.scheme == "centralized":
            self.finish()
            clock = compute_clock(self.s.time.compute)
            t0 = clock()
            # LTI's last-resort guesses (trust NONE) are left out here as in the distributed
            # schemes: started from a guess tens of metres off, the joint solve of a 100-UAV
            # formation diverged (docs/ARCHITECTURE.md); they keep their LTI placement.
            rec = self.record
            placed = {i: p for i, p in rec.lti_states.items() if i not in rec.guesses}
            res = centralized_solve(self.s, self.suite, placed)
            dt = clock() - t0
            rec.centralized = res
            rec.states = {**rec.lti_states, **res.states}
            rec.virtual_ms = rec.virtual_ms + dt * 1e3 * self.s.time.compute_scale
            rec.converged = res.converged
            rec.stop_reasons = {i: "centralized" for i in self.ids}
            return rec
        self.run_iterations()
        return self.record
