"""summary.json's ``periods``: one row per estimation period of an online run (``motion.periods``).

A run over P periods is one sequence of phases; a ``period`` phase starts each period after the
first (schemes/online.py). This module cuts the run record at those phases and judges each
period on its own: the states each UAV ended the period with (its ``period_end`` record; the
last period's ``final`` record; for a UAV that died in the period, its last traced state) against
that period's truth, in UAV 1's body frame of the period; which UAVs that period's measurements
determine; the radio packets and virtual time of the period's iterations; and the centralized
solution of the period -- every measurement of the period in one solve, from the same start
the distributed run had (its LTI states of the period, LTI's guesses kept at their placement),
as the single-period baseline is. Both executors' run records go through the same code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import pdist

from uavrel.graph.problem import compile_problem
from uavrel.lie import Pose
from uavrel.metrics import accuracy
from uavrel.observability import Observability, analyse
from uavrel.runtime.record import RunRecord
from uavrel.scenario import Scenario
from uavrel.schemes.assembly import centralized_problem, centralized_solve
from uavrel.schemes.schedule import LTI_KINDS, PhaseKind
from uavrel.sensors.suite import SensorSuite
from uavrel.summary import PHASE_OF_TYPE

#: Local-graph edge types, as Table I counts them.
EDGE_TYPES = ("distance", "detection", "common_view")

#: Phase kinds charged to a period's initialisation (its LTI and the ``period`` phase itself).
INIT_KINDS = {str(k) for k in LTI_KINDS} | {str(PhaseKind.PERIOD)}


@dataclass
class PeriodResult:
    """One period: its row for summary.json and what the top-level summary of the last one needs."""

    row: dict
    states: dict[int, Pose]
    lti_states: dict[int, Pose]
    truth: dict[int, Pose]
    determined: list[int]
    guesses: set[int]
    central: dict[int, Pose]
    obs: Observability
    events: list[dict]


def truth_periods(suite: SensorSuite, s: Scenario, periods: int) -> list[tuple[int, float, dict[int, Pose]]]:
    """(period, mission time, truth in UAV 1's body frame) of every period, for truth.json."""
    return [(p, p * s.motion.period_s, suite.world.poses_uav1(p)) for p in range(periods)]


def mean_distance(poses: dict[int, Pose]) -> float:
    """Mean distance between every pair of UAVs (m); 0 for fewer than two."""
    pts = np.array([q.t for _, q in sorted(poses.items())], dtype=float)
    if len(pts) < 2:
        return 0.0
    return float(np.mean(pdist(pts)))


def _in(e: dict, lo: int, hi: int) -> bool:
    ph = e.get("phase")
    return isinstance(ph, int) and lo <= ph < hi


def period_result(s: Scenario, suite: SensorSuite, rec: RunRecord, p: int) -> PeriodResult:
    """Period ``p`` of the run record ``rec`` (see the module docstring)."""
    starts = rec.period_starts
    lo, hi = starts[p], (starts[p + 1] if p + 1 < len(starts) else 2**62)
    evs = [e for e in rec.events if _in(e, lo, hi)]
    ends = rec.period_ends.get(p, {})
    states: dict[int, Pose] = {}
    lti: dict[int, Pose] = {}
    for e in evs:       # traced states: the fallback of a UAV without an end record (it died)
        if e["ev"] == "state":
            states[e["uav"]] = Pose.from_dict(e)
            if e["kind"] in INIT_KINDS:
                lti[e["uav"]] = Pose.from_dict(e)
    guesses: set[int] = set()
    for i, end in ends.items():
        if end.get("pose") is not None:
            states[i] = Pose.from_dict(end["pose"])
        else:
            states.pop(i, None)
        if end.get("lti_pose") is not None:
            lti[i] = Pose.from_dict(end["lti_pose"])
        if end.get("stop_reason") == "lti_guess":
            guesses.add(i)
    truth = suite.world.poses_uav1(p)
    placed = {i: q for i, q in lti.items() if i not in guesses}
    if 1 in placed:
        res = centralized_solve(s, suite, placed, period=p)
        central = {**lti, **res.states}
    else:
        central = dict(lti)
    prob, _ = centralized_problem(s, suite, set(central) | {1}, period=p)
    obs = analyse(compile_problem(prob), prob.free, {i: truth[i] for i in set(central) | {1}})
    determined = [i for i in obs.determined(sorted(states)) if i not in guesses]
    pk = {"init": 0, "iteration": 0, "fix": 0}
    for e in evs:
        if e["ev"] == "sent" and e["type"] in PHASE_OF_TYPE:
            pk[PHASE_OF_TYPE[e["type"]]] += 1
    phases = [e for e in evs if e["ev"] == "phase"]
    iter_ms = sum(e["duration_ms"] for e in phases if e["kind"] not in INIT_KINDS)
    init_ms = sum(e["duration_ms"] for e in phases if e["kind"] in INIT_KINDS)
    rounds = max((e["iteration"] for e in evs if e["ev"] == "state" and e["kind"] == "iterate"), default=0)
    acc_all = accuracy(states, truth)
    # Fig. 13d: the mean local-graph edges per UAV by type (over the UAVs that ended the period with a
    # graph; a DGS / ASAPP UAV's are the measurements touching it, schemes/assembly.node_edges)
    # and the mean distance between the UAVs (truth), which the period's edges are set against
    graphs = [end["edges"] for end in ends.values() if end.get("edges") is not None]
    edges = {t: sum(g.get(t, 0.0) for g in graphs) / len(graphs) for t in EDGE_TYPES} if graphs else None
    n = s.n_uavs
    row = {
        "period": p, "time_s": round(p * s.motion.period_s, 9), "first_phase": lo,
        "virtual_time_end_ms": phases[-1]["virtual_ms"] if phases else None,
        "rmse_all": acc_all.to_dict(), "rmse_determined": accuracy(states, truth, determined).to_dict(),
        "centralized_rmse_all": accuracy(central, truth, list(states)).to_dict(),
        "centralized_rmse_determined": accuracy(central, truth, determined).to_dict(),
        "n_initialised": len(states), "n_determined": len(determined),
        "n_lti": sum(1 for i, end in ends.items() if end.get("init_method") not in ("carried", "root", None)),
        "rounds": rounds,
        "iteration_packets_per_uav_mean": pk["iteration"] / n, "init_packets_per_uav_mean": pk["init"] / n,
        "iteration_virtual_time_ms": iter_ms, "lti_virtual_time_ms": init_ms,
        "edges_per_uav": edges, "mean_distance_m": mean_distance(truth),
        "ended": sorted(ends), "missing": sorted(set(range(1, n + 1)) - set(ends)),
        # heard nobody in the period (out of radio range): its state is its carried prediction
        "cut_off": sorted(i for i, end in ends.items() if end.get("heard") == 0 and i != 1),
    }
    return PeriodResult(row, states, lti, truth, determined, guesses, central, obs, evs)


def period_results(s: Scenario, suite: SensorSuite, rec: RunRecord) -> list[PeriodResult]:
    """Every period the run reached, in order."""
    return [period_result(s, suite, rec, p) for p in range(len(rec.period_starts))]
