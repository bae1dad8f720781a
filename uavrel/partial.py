"""What an interrupted run got through, from its trace: ``uavrel report`` on a run directory
without ``summary.json``.

A swarm stopped by Ctrl-C (or a timeout, or a failed process) leaves its inputs
(``scenario.yaml``, ``truth.json``), ``processes.json`` and each process's JSONL trace, but no
summary: the launcher writes ``summary.json`` only for a run that ended (uavrel/swarm.py). The
trace still holds every radio packet, drop and control message, the scheduler's phases and each
UAV's state after each phase, so this module rebuilds the figures those give with the same
functions the summary uses (:mod:`uavrel.summary`, :mod:`uavrel.metrics`). What it cannot give
without the finished run, it leaves out: which UAVs the measurements determine (the RMSEs are
over every UAV with an estimate), the verdict, the distance to the centralized solution.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from pathlib import Path

from uavrel.lie import Pose
from uavrel.metrics import accuracy
from uavrel.summary import drops_by_cause, packet_counts, per_round


class PartialRunError(ValueError):
    """A directory with too little in it to report on; one line."""


def _scenario_fields(run: Path) -> dict:
    import yaml

    try:
        doc = yaml.safe_load((run / "scenario.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise PartialRunError(f"{run}: no summary.json and no readable scenario.yaml ({exc})") from None
    est = doc.get("estimation") or {}
    return {"name": doc.get("name", "?"), "n_uavs": int(doc.get("n_uavs", 0)), "seed": doc.get("seed"),
            "scheme": est.get("scheme", "ripple"), "model": est.get("model", "pbm")}


def _truth(truth: dict) -> dict[int, Pose]:
    poses = (truth.get("periods") or [{}])[0].get("poses", {})
    return {int(k): Pose.from_dict(v) for k, v in poses.items()}


class _Kinds:
    """The records of ``events`` of the given kinds, filtered anew on each iteration, so a lazily
    read trace is never held in memory; a :class:`uavrel.report.RunEvents` is asked for them
    (``only``), so that the other kinds' lines are not even decoded."""

    def __init__(self, events: Iterable[dict], kinds: frozenset[str]) -> None:
        only = getattr(events, "only", None)
        self.events, self.kinds = (only(kinds), None) if callable(only) else (events, kinds)

    def __iter__(self) -> Iterator[dict]:
        if self.kinds is None:
            return iter(self.events)
        return (e for e in self.events if e.get("ev") in self.kinds)


def partial_summary(run: Path, truth: dict, events: Iterable[dict]) -> dict:
    """A summary-shaped dict of what the trace holds, with ``partial: True`` and ``reached``
    (the last phase, its kind and round). Keys the trace cannot give are absent.

    ``events`` is iterated a few times (a list, or :class:`uavrel.report.RunEvents`, which reads
    the trace files again on each pass instead of holding a long run's records)."""
    sc = _scenario_fields(run)
    n = sc["n_uavs"]
    true = _truth(truth)
    states: dict[int, Pose] = {}
    lti_states: dict[int, Pose] = {}
    layers: dict[str, int] = {}
    stopped: set[int] = set()
    phases: list[dict] = []
    registered: set[int] = set()
    errors: list[str] = []
    rounds = 0
    for e in _Kinds(events, frozenset({"state", "phase", "register", "sched_error"})):
        ev = e["ev"]
        if ev == "phase":
            phases.append(e)
        elif ev == "register":
            if "uav" in e:
                registered.add(e["uav"])
        elif ev == "sched_error":
            if e.get("error"):
                errors.append(e["error"])
        else:
            rounds = max(rounds, e.get("iteration", 0))
            if "t" not in e:
                continue
            u = int(e["uav"])
            pose = Pose.from_dict(e)
            if e.get("initialised", True):
                states[u] = pose
                if str(e.get("kind", "")).startswith("lti"):
                    lti_states[u] = pose
            if e.get("layer") is not None:
                layers[str(u)] = int(e["layer"])
            if e.get("stopped"):
                stopped.add(u)
    if not phases:
        raise PartialRunError(f"{run}: no summary.json, and the trace has no phase: the run stopped "
                              "before its first phase (see logs/)")
    last = max(phases, key=lambda e: e["phase"])
    # LTI's phases are "lti" and its closing "lti_graph" (local graphs built): the end of LTI
    lti_ms = max((e["virtual_ms"] for e in phases if str(e.get("kind", "")).startswith("lti")), default=0.0)
    packets, nbytes = packet_counts(_Kinds(events, frozenset({"sent"})), n)
    acc = accuracy(states, true)
    procs = {}
    if (run / "processes.json").exists():
        try:
            procs = json.loads((run / "processes.json").read_text())
        except ValueError:
            procs = {}
    return {
        "partial": True, "executor": "swarm", "scheme": sc["scheme"], "model": sc["model"], "variant": None,
        "name": sc["name"], "n_uavs": n, "seed": sc["seed"],
        "reached": {"phase": last["phase"], "kind": last.get("kind"), "round": last.get("round", 0),
                    "stopped": last.get("stopped"), "alive": last.get("alive")},
        "stop_cause": errors[-1] if errors else None,
        "n_registered": len(registered), "n_initialised": len(states), "n_stopped": len(stopped),
        "rmse_all": acc.to_dict(),
        "rmse_lti": accuracy(lti_states, true).to_dict() if lti_states else None,
        "rmse_determined": {"n": acc.n},        # the convergence plot's label: over these UAVs
        "packets": packets, "bytes": nbytes, "drops": drops_by_cause(_Kinds(events, frozenset({"drop"}))),
        "per_round": per_round(_Kinds(events, frozenset({"state", "phase"})), true, lti_states),
        "virtual_time_ms": last["virtual_ms"], "lti_virtual_time_ms": lti_ms,
        "iteration_virtual_time_ms": last["virtual_ms"] - lti_ms,
        "rounds": rounds,
        "layers": layers, "states": {str(k): v.to_dict() for k, v in sorted(states.items())},
        "returncodes": procs.get("returncodes", {}), "stopped_by_launcher": procs.get("stopped_by_launcher", {}),
    }
