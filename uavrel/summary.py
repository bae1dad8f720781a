"""summary.json from trace events: the figures DESIGN.md lists, the same for both executors.

Both executors record the same events (``sent`` / ``recv`` / ``drop`` radio packets,
``phase`` records of the planner, ``state`` records of each node after each phase), so
one function turns either run into its summary.
"""

from __future__ import annotations

from array import array
from collections import defaultdict
from collections.abc import Iterable, Mapping

import numpy as np

from uavrel.lie import Pose, R_from_quat
from uavrel.metrics import accuracy, distance_between
from uavrel.schemes.paper_time import PAPER_SCHEMES, paper_clock

PHASE_OF_TYPE = {"init": "init", "state": "iteration", "cup": "iteration", "cdown": "iteration", "fix": "fix",
                 "dgs": "iteration", "asapp": "iteration"}
SYNC_TYPES = ("cup", "cdown")     # the once-per-round convergecast / broadcast (schemes/sync.py)


def packet_counts(events: Iterable[dict], n_uavs: int) -> tuple[dict, dict]:
    """Radio packets and bytes sent, per phase of the algorithm (init vs iteration; LTI frame fixes,
    estimation.lti_frames, apart from the Init_cmds)."""
    pk = {"init": 0, "iteration": 0, "sync": 0, "fix": 0}
    by = {"init": 0, "iteration": 0, "sync": 0, "fix": 0}
    for e in events:
        if e["ev"] == "sent" and e["type"] in PHASE_OF_TYPE:
            k = PHASE_OF_TYPE[e["type"]]
            pk[k] += 1
            by[k] += e["bytes"]
            if e["type"] in SYNC_TYPES:      # part of the iteration phase, also given apart
                pk["sync"] += 1
                by["sync"] += e["bytes"]
    def out(d: dict) -> dict:
        return {"init_total": d["init"], "iteration_total": d["iteration"],
                "init_per_uav_mean": d["init"] / n_uavs, "iteration_per_uav_mean": d["iteration"] / n_uavs,
                "sync_total": d["sync"], "sync_per_uav_mean": d["sync"] / n_uavs,
                "fix_total": d["fix"], "fix_per_uav_mean": d["fix"] / n_uavs}
    return out(pk), out(by)


def per_uav_packets(events: Iterable[dict]) -> dict[int, dict[str, int]]:
    """Packets sent per UAV per phase (paper Fig. 12)."""
    out: dict[int, dict[str, int]] = defaultdict(lambda: dict.fromkeys(PHASE_OF_TYPE.values(), 0))
    for e in events:
        if e["ev"] == "sent" and e["type"] in PHASE_OF_TYPE:
            out[e["uav"]][PHASE_OF_TYPE[e["type"]]] += 1
    return dict(out)


def drops_by_cause(events: Iterable[dict]) -> dict[str, int]:
    out: dict[str, int] = defaultdict(int)
    for e in events:
        if e["ev"] == "drop":
            out[e["cause"]] += e.get("count", 1)     # a run record's out-of-range drops come counted per phase
    return dict(out)


def per_round(events: list[dict], truth: Mapping[int, Pose], lti_states: Mapping[int, Pose],
              ids: Iterable[int] | None = None, clock: Mapping[int, float] | None = None) -> list[dict]:
    """RMSE after each round: the states after the last phase in which the round count was reached
    (its virtual time from ``clock``, phase index -> ms, default the phase records' physical clock)."""
    states = dict(lti_states)
    vt: dict[int, float] = {e["phase"]: e["virtual_ms"] for e in events if e["ev"] == "phase"}
    vt.update(clock or {})
    # Each iterate record packed as 9 doubles (uav, iteration, q, t) rather than kept as its dict:
    # a long run (DGS on 100 UAVs) writes hundreds of thousands of them.
    by_phase: dict[int, array] = defaultdict(lambda: array("d"))
    for e in events:
        if e["ev"] == "state" and e["kind"] == "iterate":
            by_phase[e["phase"]].extend((e["uav"], e["iteration"], *e["q"], *e["t"]))
    rows: dict[int, dict] = {}
    rnd = 0
    ids = list(ids) if ids is not None else None
    for ph in sorted(by_phase):
        for r in np.frombuffer(by_phase[ph]).reshape(-1, 9):
            states[int(r[0])] = Pose(R_from_quat(r[2:6].copy()), r[6:9].copy())
            rnd = max(rnd, int(r[1]))
        a = accuracy(states, truth, ids)
        rows[rnd] = {"round": rnd, "phase": ph, "rmse_t_m": a.rmse_t_m, "rmse_r_deg": a.rmse_r_deg,
                     "rmse_r_geodesic_deg": a.rmse_r_geodesic_deg, "virtual_time_ms": vt.get(ph, 0.0)}
    return [rows[k] for k in sorted(rows)]


def build_summary(*, scheme: str, model: str, variant: str | None, n_uavs: int, seed: int, converged: bool,
                  events: list[dict], states: Mapping[int, Pose], lti_states: Mapping[int, Pose],
                  truth: Mapping[int, Pose], determined: list[int], edges: Mapping[str, float],
                  virtual_ms: float, lti_virtual_ms: float, wall_s: float, observability: dict,
                  layers: Mapping[int, int], init_methods: Mapping[int, str], stop_reasons: Mapping[int, str],
                  centralized: Mapping[int, Pose] | None = None, executor: str = "sim",
                  sync: list[dict] | None = None, well_determined: list[int] | None = None,
                  compute_clock: str = "modelled", time_accounting: str = "physical") -> dict:
    """The summary dict written to summary.json.

    Iteration time is recorded under both accountings (``iteration_virtual_time_physical_ms``,
    ``iteration_virtual_time_paper_ms``: schemes/paper_time.py); ``time_accounting`` says which
    one the headline virtual times and the per-round times use. LTI is charged physically in both;
    a centralized run's paper time is its physical time (it has no iteration phases).
    """
    est_ids = [i for i in states]
    acc_all = accuracy(states, truth, est_ids)
    acc_det = accuracy(states, truth, determined)
    packets, nbytes = packet_counts(events, n_uavs)
    rounds = max((e["iteration"] for e in events if e["ev"] == "state"), default=0)
    physical_ms = virtual_ms - lti_virtual_ms
    # the paper's accounting (section V-C) exists for its three schemes; any other scheme (and
    # the centralized baseline) is charged its physical clock under both accountings
    accounted = scheme in PAPER_SCHEMES
    paper = paper_clock(events, scheme) if accounted else {}
    paper_ms = (paper[max(paper)] if paper else 0.0) if accounted else physical_ms
    if time_accounting not in ("physical", "paper"):
        raise ValueError(f"unknown time accounting {time_accounting!r}")
    iter_ms = paper_ms if time_accounting == "paper" else physical_ms
    round_clock = {ph: lti_virtual_ms + t for ph, t in paper.items()} if time_accounting == "paper" else None
    summary = {
        "executor": executor, "scheme": scheme, "model": model, "variant": variant, "n_uavs": n_uavs,
        "seed": seed, "converged": converged, "rounds": rounds,
        "rmse_t_m": acc_det.rmse_t_m, "rmse_r_deg": acc_det.rmse_r_deg,
        "rmse_r_geodesic_deg": acc_det.rmse_r_geodesic_deg,
        "rmse_all": acc_all.to_dict(), "rmse_determined": acc_det.to_dict(),
        "rmse_lti": accuracy(lti_states, truth, determined).to_dict(),
        "rmse_well_determined": accuracy(states, truth, well_determined if well_determined is not None
                                         else determined).to_dict(),
        "virtual_time_ms": lti_virtual_ms + paper_ms if time_accounting == "paper" else virtual_ms,
        "lti_virtual_time_ms": lti_virtual_ms,
        "iteration_virtual_time_ms": iter_ms, "time_accounting": time_accounting,
        "iteration_virtual_time_physical_ms": physical_ms, "iteration_virtual_time_paper_ms": paper_ms,
        "compute_clock": compute_clock,
        "wall_time_s": wall_s,
        "packets": packets, "bytes": nbytes, "drops": drops_by_cause(events),
        "per_round": per_round(events, truth, lti_states, determined, round_clock),
        "edges": dict(edges), "observability": observability,
        "n_initialised": len(states), "n_determined": len(determined),
        "layers": {str(k): v for k, v in sorted(layers.items())}, "n_layers": max(layers.values(), default=0),
        "init_methods": {str(k): v for k, v in sorted(init_methods.items())},
        "stop_reasons": {str(k): v for k, v in sorted(stop_reasons.items())},
        "states": {str(k): v.to_dict() for k, v in sorted(states.items())},
    }
    if scheme != "centralized":
        # who the verdict left out (docs/RUNTIME.md "Verdict and exit codes"): crashed and dropped
        # UAVs (a swarm's), and the quorum of UAVs alive to the end with an estimate of their own
        from uavrel.verdict import ESTIMATED_STOPS, LOST_STOPS, quorum_needed, verdict

        summary["crashed"] = sorted(i for i, r in stop_reasons.items() if r in ("died", "no_final_record"))
        summary["dropped"] = sorted(i for i, r in stop_reasons.items() if r == "dropped")
        have = sorted(i for i, r in stop_reasons.items() if r in ESTIMATED_STOPS and r not in LOST_STOPS)
        summary["quorum"] = {"needed": quorum_needed(n_uavs), "alive_estimated": len(have),
                             "met": len(have) >= quorum_needed(n_uavs)}
        summary["verdict"] = "converged" if converged else (verdict(stop_reasons, n_uavs)[1] or "did not converge")
    if sync:
        # the root's decisions, one per sync cycle (schemes/sync.py): global cost, accept, stop
        summary["sync"] = {"cycles": len(sync), "accepted": sum(1 for d in sync if d["accept"]),
                           "final_cost": sync[-1]["cost"], "stopped_globally": bool(sync[-1]["stop"]),
                           "decisions": sync}
    if centralized is not None:
        summary["distance_to_centralized"] = distance_between(states, centralized, determined).to_dict()
    return summary
