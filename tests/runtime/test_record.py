"""The run record (uavrel/runtime/record.py): out-of-range drops are kept as counts per UAV and
phase, and every summary figure read from them is what the individual records give."""

from __future__ import annotations

from uavrel.runtime.record import OUT_OF_RANGE, out_of_range_counts
from uavrel.scenario import load_scenario
from uavrel.sim import InProcessExecutor
from uavrel.summary import drops_by_cause

from conftest import SCENARIOS


def test_out_of_range_drops_become_one_counted_record_per_phase() -> None:
    evs = ([{"ev": "drop", "cause": OUT_OF_RANGE, "phase": 2, "src": j} for j in (3, 4, 5)]
           + [{"ev": "drop", "cause": OUT_OF_RANGE, "phase": 3, "src": 3},
              {"ev": "drop", "cause": "loss", "phase": 2, "src": 6},
              {"ev": "recv", "phase": 2, "src": 7}])
    got = sorted(out_of_range_counts(9, evs), key=lambda e: e["phase"])
    assert got == [{"ev": "drop", "uav": 9, "phase": 2, "cause": OUT_OF_RANGE, "count": 3},
                   {"ev": "drop", "uav": 9, "phase": 3, "cause": OUT_OF_RANGE, "count": 1}]
    assert drops_by_cause(got + [evs[4]]) == {OUT_OF_RANGE: 4, "loss": 1}


def test_a_runs_drop_counts_equal_its_trace_records() -> None:
    s = load_scenario(SCENARIOS / "synthetic-quickstart.yaml", ["network.loss=0.1"])
    ex = InProcessExecutor(s)
    rec = ex.run()
    traced = [e for t in rec.traces.values() for e in t if e["ev"] == "drop"]
    assert drops_by_cause(traced) == drops_by_cause(rec.events)
    assert drops_by_cause(rec.events)[OUT_OF_RANGE] > len([e for e in rec.events if e["ev"] == "drop"])


def test_the_sims_streamed_record_equals_the_record_of_its_trace_files(tmp_path) -> None:
    """uavrel sim builds its run record from its spooled traces one record at a time, its packet
    records spooled too; the same function over the trace files it wrote (as a swarm's merge
    reads them, every record decoded, into a list) gives the same record."""
    from uavrel.rundir import write_traces
    from uavrel.runtime.record import run_record
    from uavrel.runtime.tracing import JsonlSpool
    from uavrel.trace import read_trace

    s = load_scenario(SCENARIOS / "synthetic-quickstart.yaml", ["network.loss=0.1"])
    rec = InProcessExecutor(s).run()
    assert isinstance(rec.events, JsonlSpool) and len(rec.events) > 0
    write_traces(tmp_path, rec.traces)
    for name, tr in rec.traces.items():     # the run directory's files are the spooled ones
        assert (tmp_path / "trace" / f"{name}.jsonl").read_bytes() == tr.path.read_bytes()
    files = {i: list(read_trace(tmp_path / "trace" / f"uav-{i:03d}.jsonl")) for i in range(1, s.n_uavs + 1)}
    ref, _ = run_record(s, list(read_trace(tmp_path / "trace" / "scheduler.jsonl")), files, rec.wall_s)
    assert isinstance(ref.events, list) and list(rec.events) == ref.events
    poses = lambda d: {i: p.to_dict() for i, p in d.items()}  # noqa: E731
    assert poses(rec.states) == poses(ref.states) and poses(rec.lti_states) == poses(ref.lti_states)
    assert rec.stop_reasons == ref.stop_reasons and rec.period_ends == ref.period_ends
    assert (rec.edges, rec.virtual_ms, rec.converged, rec.layers) == (ref.edges, ref.virtual_ms, ref.converged,
                                                                     ref.layers)


def test_sim_traces_are_on_disk_during_the_run_not_in_memory() -> None:
    """Between phases every process's records are in its spool file already, and each trace
    holds at most FLUSH_BYTES of them in memory."""
    from uavrel.runtime.tracing import FLUSH_BYTES

    s = load_scenario(SCENARIOS / "synthetic-quickstart.yaml")
    ex = InProcessExecutor(s)
    ex.run_lti()
    traces = [ex.sched_trace, *ex.traces.values()]
    sizes = sum(t.path.stat().st_size + len(t._pending) for t in traces)
    assert all(len(t._pending) < FLUSH_BYTES + 2**16 for t in traces)
    assert sizes == sum(len(line) for t in traces for line in t.lines())
    before = sum(t.path.stat().st_size for t in traces)
    ex.run_iterations()
    assert sum(t.path.stat().st_size for t in traces) > before
