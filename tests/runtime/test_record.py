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
