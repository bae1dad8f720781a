"""The paper's time accounting (section V-C, schemes/paper_time.py) beside the physical clock."""

from __future__ import annotations

from pathlib import Path

import pytest

from uavrel.scenario import NetworkConfig
from uavrel.schemes.paper_time import paper_clock, paper_iteration_ms, phase_charges
from uavrel.schemes.schedule import Phase, Planner, active_degrees

# 125 bytes at 1 Mbit/s: 1.0 ms on air, so one slot (with the 0.2 ms guard) is s = 1.2 ms
NET = NetworkConfig(bitrate_bps=1e6, guard_ms=0.2, latency_ms=1.0)
S, LAT = 1.2, 1.0


def _line(n: int) -> dict[int, set[int]]:
    return {i: {j for j in (i - 1, i + 1) if 1 <= j <= n} for i in range(1, n + 1)}


def _ph(index: int, active: list[int], compute: float, *, kind: str = "iterate", slots: int = 1,
        deg: int = 0, deg_l: int = 0, recv: float = 0.0, sent: bool = True) -> dict:
    return {"ev": "phase", "phase": index, "kind": kind, "active": active, "slots": slots,
            "compute_ms": compute, "recv_ms": recv, "max_bytes": 125 if sent else 0,
            "n_sent": len(active) if sent else 0, "max_degree": deg, "max_layer_degree": deg_l,
            "slot_ms": S, "latency_ms": LAT if sent else 0.0}


def test_degrees_of_a_three_node_line() -> None:
    line = _line(3)                                        # 1 - 2 - 3
    assert active_degrees([1, 2, 3], line, {1: 1, 2: 2, 3: 3}) == (2, 0)   # Δ = 2 (node 2), Δ_L = 0
    assert active_degrees([1, 2, 3], line, {1: 1, 2: 2, 3: 2}) == (2, 1)   # 2 and 3 share layer 2
    assert active_degrees([1, 3], line, {1: 1, 2: 2, 3: 3}) == (0, 0)      # 2 not active: no edge
    tri = {1: {2, 3}, 2: {1, 3}, 3: {1, 2}}
    assert active_degrees([1, 2, 3], tri, {1: 1, 2: 2, 3: 2}) == (2, 1)


def test_parallel_and_ripple_phases_cost_d_plus_delta_s() -> None:
    # a parallel phase on the line 1 - 2 - 3 (three TDMA slots physically) and one in which only
    # two non-adjacent nodes are left: d + Δ·s + one latency, d = compute + receive processing
    par = [_ph(5, [1, 2, 3], 3.0, slots=3, deg=2, recv=0.5), _ph(6, [1, 3], 2.0, slots=1, deg=0)]
    c = phase_charges(par, "parallel", None)
    assert c == pytest.approx({5: 3.5 + 2 * S + LAT, 6: 2.0 + 0 * S + LAT})
    # RIPPLE charges Δ_L, not Δ (line 2 - 3 - 4 with 3 and 4 in one layer: Δ = 2, Δ_L = 1)
    rip = [_ph(5, [2, 3, 4], 3.0, slots=3, deg=2, deg_l=1), _ph(6, [1, 3], 2.0, slots=2, deg=0, deg_l=0)]
    assert phase_charges(rip, "ripple", None) == pytest.approx({5: 3.0 + S + LAT, 6: 2.0 + LAT})
    # a phase in which nobody sent pays no air and no latency; LTI phases are not counted;
    # a sync phase (not in the paper) is charged as the physical clock charges it: its slots
    mixed = [_ph(1, [1], 9.0, kind="lti", slots=1), _ph(7, [1, 2, 3], 1.5, deg=2, sent=False),
             _ph(8, [2, 3], 0.5, kind="coarse_up", slots=2, deg=1)]
    assert phase_charges(mixed, "parallel", None) == pytest.approx({7: 1.5, 8: 0.5 + 2 * S + LAT})


def test_sequential_charges_every_node_every_round_even_stopped() -> None:
    # nodes 2, 3, 4 iterate; 3 stops after round 1, 2 after round 2; 4 runs three rounds
    seq = [_ph(10, [2], 1.0), _ph(11, [3], 2.0), _ph(12, [4], 3.0),      # round 1
           _ph(13, [2], 1.5), _ph(14, [4], 3.5),                          # round 2: 3 skipped
           _ph(15, [4], 4.0)]                                             # round 3: 2 and 3 skipped
    one = S + LAT                                                         # (s + latency) per node
    c = phase_charges(seq, "sequential", None)
    assert c[10] == pytest.approx(1.0 + one) and c[13] == pytest.approx(1.5 + one)
    assert c[14] == pytest.approx(3.5 + one + (2.0 + one))                # + 3's last phase
    assert c[15] == pytest.approx(4.0 + one + (1.5 + one) + (2.0 + one))  # + 2's and 3's last
    # N·(d + s) per round, N = 3 and P = 3: nine node charges
    total = (1.0 + 2.0 + 3.0) + (1.5 + 2.0 + 3.5) + (1.5 + 2.0 + 4.0) + 9 * one
    assert paper_iteration_ms(seq, "sequential", None) == pytest.approx(total)
    clock = paper_clock(seq, "sequential", None)
    assert list(clock) == [10, 11, 12, 13, 14, 15] and clock[15] == pytest.approx(total)
    # re-timed on another radio: the recorded slot and latency give way to the new ones
    slow = NetworkConfig(bitrate_bps=5e5, guard_ms=0.0, latency_ms=0.0)   # 2 ms per message
    assert paper_iteration_ms(seq, "sequential", slow) == pytest.approx(total - 9 * one + 9 * 2.0)
    with pytest.raises(ValueError):
        phase_charges(seq, "centralized", None)


def test_planner_traces_the_degrees_of_each_phase(make_report) -> None:
    p = Planner("parallel", [1, 2, 3, 4], _line(4), NetworkConfig())
    reports = {i: make_report(i, i, phase=9) for i in range(1, 5)}
    p.on_reports(Phase(9, "iterate", (2, 3, 4), {2: 0, 3: 1, 4: 2}), reports)
    b = p.last_breakdown()
    assert (b["max_degree"], b["max_layer_degree"], b["latency_ms"]) == (2, 0, 1.0)
    assert b["slot_ms"] == pytest.approx(100 * 8 / 2e6 * 1e3 + 0.2)


def test_sim_records_both_accountings_and_paper_sets_the_headline() -> None:
    from uavrel.experiment import Config, Experiment
    from uavrel.scenario import load_scenario

    path = Path(__file__).resolve().parents[2] / "scenarios" / "synthetic-quickstart.yaml"
    keys = ("iteration_virtual_time_ms", "iteration_virtual_time_physical_ms", "iteration_virtual_time_paper_ms")
    out = {}
    for acc in ("physical", "paper"):
        exp = Experiment(load_scenario(path, [f"time.accounting={acc}"]))
        for scheme in ("ripple", "sequential"):
            rec, s = exp.run(Config(scheme, "pbm"))
            assert all(k in s for k in keys) and s["time_accounting"] == acc
            out[acc, scheme] = s
            # the summary's figure is the trace's, re-timed on the scenario's own radio
            assert paper_iteration_ms(rec.events, scheme, exp.s.network) == pytest.approx(
                s["iteration_virtual_time_paper_ms"], rel=1e-12)
    for scheme in ("ripple", "sequential"):
        phys, paper = out["physical", scheme], out["paper", scheme]
        # the option changes only which figure heads the summary, not the run. The modelled compute
        # time of a step is a difference of this process's running operation totals, so its last
        # bits depend on what ran before in the process (other tests): equal to 1e-9, as between
        # the two executors
        for k in keys[1:]:
            assert phys[k] == pytest.approx(paper[k], rel=1e-9)
        assert phys["iteration_virtual_time_ms"] == phys["iteration_virtual_time_physical_ms"]
        assert paper["iteration_virtual_time_ms"] == paper["iteration_virtual_time_paper_ms"]
        assert paper["virtual_time_ms"] == pytest.approx(paper["lti_virtual_time_ms"]
                                                         + paper["iteration_virtual_time_paper_ms"])
        assert paper["per_round"][-1]["virtual_time_ms"] == pytest.approx(paper["virtual_time_ms"])
        assert phys["per_round"][-1]["virtual_time_ms"] == pytest.approx(phys["virtual_time_ms"])
    # the two clocks differ on this run: Δ_L slots for RIPPLE, every node every round for sequential
    r, q = out["physical", "ripple"], out["physical", "sequential"]
    assert r["iteration_virtual_time_paper_ms"] < r["iteration_virtual_time_physical_ms"]
    assert q["iteration_virtual_time_paper_ms"] > q["iteration_virtual_time_physical_ms"]
