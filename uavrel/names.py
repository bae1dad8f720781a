"""The names of a run's processes and files, in one place.

A UAV id gives its process name (``uav-003``), its trace (``trace/uav-003.jsonl``), its log
(``logs/uav-003.log``) and its captured output (``logs/uav-003.out``); the services are named
``scheduler``, ``tracker`` and ``router``. Its Zenoh keys come from :mod:`uavrel.net.keys` and its
credentials' file name from :mod:`uavrel.net.auth`. Logs, traces and process lists therefore read
the same in both executors and on every host.
"""

from __future__ import annotations

from pathlib import Path

#: The file the scheduler writes once it listens: its run id and real locators (the launcher polls it).
LOCATOR_FILE = "sched.json"
SCHEDULER = "scheduler"
TRACKER = "tracker"


def proc_name(who: int | str) -> str:
    """Process name of a UAV id (``uav-003``) or a service (``scheduler``)."""
    return f"uav-{who:03d}" if isinstance(who, int) else str(who)


def trace_path(run_dir: Path, who: int | str) -> Path:
    return Path(run_dir) / "trace" / f"{proc_name(who)}.jsonl"


def log_path(run_dir: Path, who: int | str) -> Path:
    return Path(run_dir) / "logs" / f"{proc_name(who)}.log"


def out_path(run_dir: Path, who: int | str) -> Path:
    """Where the launcher captures a child's stdout and stderr."""
    return Path(run_dir) / "logs" / f"{proc_name(who)}.out"


def uav_of(name: str) -> int | None:
    """The UAV id of a process name (``uav-003`` -> 3), None for a service."""
    return int(name[4:]) if name.startswith("uav-") and name[4:].isdigit() else None
