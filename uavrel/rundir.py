"""The run directory layout of DESIGN.md, written the same way by both executors."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path

from uavrel.camera import Camera
from uavrel.graph.measurements import MeasurementSet
from uavrel.lie import Pose
from uavrel.scenario import Scenario, scenario_to_yaml
from uavrel.trace import atomic_write_text, dumps, read_trace, write_all


class RunDirError(RuntimeError):
    """The run directory cannot be used (taken, not empty, no space): one line for the user."""


#: What a run writes at least (inputs, traces, summary), and per UAV (traces, logs): a swarm
#: of 10 UAVs wrote 0.45 MB to quickstart's run directory; the estimate is ~10x that.
MIN_FREE_BYTES = 20 * 2**20
FREE_BYTES_PER_UAV = 1 * 2**20

CLAIM_FILE = ".claimed"


def _dump(path: Path, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=1))


def claim_run_dir(out: Path) -> Path:
    """Take ``out`` for one run, atomically: it may exist only as an empty folder, and of several
    processes claiming the same folder at once exactly one wins (``O_EXCL`` on a claim file); the
    others get :class:`RunDirError`. Nothing is overwritten."""
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(p.name != CLAIM_FILE for p in out.iterdir())):
        raise RunDirError(f"--out {out}: exists and is not empty; choose a new folder (nothing was overwritten)")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd = os.open(out / CLAIM_FILE, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        raise RunDirError(f"--out {out}: taken by another run just now; choose a new folder") from None
    except OSError as exc:
        raise RunDirError(f"--out {out}: cannot create ({exc.strerror})") from None
    try:
        with contextlib.suppress(OSError):      # the claim is the file's existence; its content a courtesy
            write_all(fd, f"{os.getpid()}\n".encode())
    finally:
        os.close(fd)
    return out


def check_free_space(run: Path, n_uavs: int) -> None:
    """:class:`RunDirError` when ``run``'s file system has less free space than the run would write
    (an estimate: :data:`MIN_FREE_BYTES` + :data:`FREE_BYTES_PER_UAV` per UAV)."""
    need = MIN_FREE_BYTES + FREE_BYTES_PER_UAV * n_uavs
    try:
        free = shutil.disk_usage(run).free
    except OSError as exc:
        raise RunDirError(f"{run}: cannot read the free space ({exc.strerror})") from None
    if free < need:
        raise RunDirError(f"{run}: only {free / 2**20:.1f} MB free on its file system, the run needs about "
                          f"{need / 2**20:.0f} MB; free some space or choose another --out")


def write_inputs(run: Path, s: Scenario, truth_periods: list[tuple[int, float, Mapping[int, Pose]]],
                 ms: MeasurementSet, camera: Camera, period: int = 0) -> None:
    """scenario.yaml, truth.json and measurements.json."""
    run.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run / "scenario.yaml", scenario_to_yaml(s))
    _dump(run / "truth.json", {"frame": "uav1-body", "periods": [
        {"period": p, "time_s": t, "poses": {str(i): T.to_dict() for i, T in sorted(poses.items())}}
        for p, t, poses in truth_periods]})
    _dump(run / "measurements.json", {"frame": "uav1-body", "period": period, "camera": camera.to_dict(),
                                      **ms.to_dict()})


def write_traces(run: Path, traces: Mapping[str, Iterable[dict]]) -> None:
    """One JSONL trace per process (``traces``: records by process name), as a swarm writes them.
    A record holder with ``dump`` (a :mod:`uavrel.runtime.tracing` trace) puts its JSONL text
    there as it is: a spooled trace's file is linked (or copied in blocks), so no trace is read
    into memory."""
    tdir = run / "trace"
    tdir.mkdir(parents=True, exist_ok=True)
    for name, evs in traces.items():
        path = tdir / f"{name}.jsonl"
        if hasattr(evs, "dump"):
            evs.dump(path)
            continue
        with open(path, "wb") as f:
            f.writelines(dumps(e) + b"\n" for e in evs)


def read_traces(run: Path) -> list[dict]:
    """All events of a run directory, file by file in name order (torn lines skipped)."""
    return [e for p in sorted((run / "trace").glob("*.jsonl")) for e in read_trace(p)]


def write_summary(run: Path, summary: dict) -> None:
    _dump(run / "summary.json", summary)
