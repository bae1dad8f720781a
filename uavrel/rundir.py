"""The run directory layout of DESIGN.md, written the same way by both executors."""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Mapping
from pathlib import Path

from uavrel.camera import Camera
from uavrel.graph.measurements import MeasurementSet
from uavrel.lie import Pose
from uavrel.scenario import Scenario, scenario_to_yaml
from uavrel.trace import read_trace


def _dump(path: Path, obj) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    tmp.replace(path)


def write_inputs(run: Path, s: Scenario, truth_periods: list[tuple[int, float, Mapping[int, Pose]]],
                 ms: MeasurementSet, camera: Camera, period: int = 0) -> None:
    """scenario.yaml, truth.json and measurements.json."""
    run.mkdir(parents=True, exist_ok=True)
    (run / "scenario.yaml").write_text(scenario_to_yaml(s))
    _dump(run / "truth.json", {"frame": "uav1-body", "periods": [
        {"period": p, "time_s": t, "poses": {str(i): T.to_dict() for i, T in sorted(poses.items())}}
        for p, t, poses in truth_periods]})
    _dump(run / "measurements.json", {"frame": "uav1-body", "period": period, "camera": camera.to_dict(),
                                      **ms.to_dict()})


def write_traces(run: Path, events: list[dict]) -> None:
    """Per-process JSONL traces: one per UAV, the planner's phases in scheduler.jsonl."""
    tdir = run / "trace"
    tdir.mkdir(parents=True, exist_ok=True)
    per: dict[str, list[dict]] = defaultdict(list)
    for e in events:
        per["scheduler" if e["ev"] == "phase" else f"uav-{e['uav']:03d}"].append(e)
    for name, evs in per.items():
        with open(tdir / f"{name}.jsonl", "w") as f:
            for e in evs:
                f.write(json.dumps(e) + "\n")


def read_traces(run: Path) -> list[dict]:
    """All events of a run directory, file by file in name order (torn lines skipped)."""
    return [e for p in sorted((run / "trace").glob("*.jsonl")) for e in read_trace(p)]


def write_summary(run: Path, summary: dict) -> None:
    _dump(run / "summary.json", summary)
