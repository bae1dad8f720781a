"""The modelled compute clock: counted operations priced by COST_US, reproducible run to run."""

from __future__ import annotations

import pytest

from uavrel import workmeter
from uavrel.clock import cpu_time_s
from uavrel.sensors.suite import SensorSuite
from uavrel.sim import InProcessExecutor


def test_a_charge_costs_its_price_and_unknown_operations_are_refused() -> None:
    t0 = workmeter.modelled_s()
    workmeter.charge("lm_solve", 3)
    assert workmeter.modelled_s() - t0 == pytest.approx(3e-6 * workmeter.COST_US["lm_solve"], rel=1e-9)
    with pytest.raises(KeyError):
        workmeter.charge("no_such_operation")


def test_since_and_recharge_replay_the_same_cost() -> None:
    before = workmeter.counts()
    t0 = workmeter.modelled_s()
    workmeter.charge("eval", 2)
    workmeter.charge("eval_factor", 17)
    ops = workmeter.since(before)
    assert ops == {"eval": 2, "eval_factor": 17}
    t1 = workmeter.modelled_s()
    workmeter.recharge(ops)
    assert workmeter.modelled_s() - t1 == pytest.approx(t1 - t0, rel=1e-9)


def test_compute_clock_choices() -> None:
    assert workmeter.compute_clock("modelled") is workmeter.modelled_s
    assert workmeter.compute_clock("measured") is cpu_time_s
    with pytest.raises(ValueError, match="unknown compute clock"):
        workmeter.compute_clock("wall")


def test_a_cached_common_view_edge_is_charged_again(quickstart) -> None:
    """In one process every node shares the suite's edge cache; the modelled clock still charges
    each node that asks for the matching and verification it would have run itself."""
    suite = SensorSuite(quickstart)
    a, b = suite.own(1, 0), suite.own(2, 0)
    t0 = workmeter.modelled_s()
    first = suite.common_view(1, a.features, 2, b.features, 50.0)
    t1 = workmeter.modelled_s()
    again = suite.common_view(2, b.features, 1, a.features, 50.0)
    t2 = workmeter.modelled_s()
    assert again is first
    assert t1 - t0 > 0 and t2 - t1 == pytest.approx(t1 - t0, rel=1e-9)


def test_modelled_virtual_times_repeat_exactly_run_to_run(quickstart) -> None:
    """Same scenario and seed, the same phase-by-phase virtual times (to rounding), which measured
    CPU time does not give (5-25% between runs on this host)."""
    assert quickstart.time.compute == "modelled"
    a = InProcessExecutor(quickstart, scheme="ripple").run()
    b = InProcessExecutor(quickstart, scheme="ripple").run()
    va = [e["virtual_ms"] for e in a.events if e["ev"] == "phase"]
    vb = [e["virtual_ms"] for e in b.events if e["ev"] == "phase"]
    assert len(va) == len(vb) > 0 and va[-1] > 0
    assert va == pytest.approx(vb, rel=1e-9)
    it = [e for e in a.events if e["ev"] == "phase" and e["kind"] == "iterate"]
    assert min(e["compute_ms"] for e in it) > 0     # every iteration phase is charged its local solves
    # ... and the measured CPU time is traced beside the charged one, per phase and per node step
    assert min(e["cpu_ms"] for e in it) > 0
    assert all(e["cpu_ms"] > 0 for e in a.events if e["ev"] == "state" and e["kind"] == "iterate")
