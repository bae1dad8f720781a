"""The memory guard: a swarm that does not fit this machine's memory is refused before anything
is spawned, in one line with the numbers.

Without it a swarm too large for the machine passes validation, starts spawning, and runs the
host out of memory part way (each agent is a Python interpreter with numpy, scipy, OpenCV and
Zenoh). The estimate is the measured peak PSS of one agent of the scenario's front end and spawn
mode (exec'd agents each hold their own interpreter; forked ones share the launcher's pages,
uavrel/runtime/zygote.py) times the agents started on this host, plus the launcher's and the
scheduler's; it is compared with the kernel's ``MemAvailable``.
"""

from __future__ import annotations

import os
from pathlib import Path

from uavrel.scenario import Scenario

#: Peak PSS of one exec'd agent (MB), median over the agents, by front end:
#: ``OPENBLAS_NUM_THREADS=1 python tools/bench_swarm.py scenarios/quickstart.yaml
#: scenarios/paper-20.yaml scenarios/synthetic-quickstart.yaml`` on the 2-core development machine
#: (rendered 117-119 MB, synthetic 76 MB at 10 and at 20 UAVs; rendered paper-100: 116 MB). An
#: agent's PSS falls towards its USS (115 / 71 MB) as more agents share the libraries' pages, so
#: the estimate errs high for large swarms.
AGENT_PSS_MB = {"rendered": 120.0, "synthetic": 76.0}
#: The same for agents forked from the launcher (``--spawn fork``, uavrel/runtime/zygote.py), which
#: share its libraries, scene and heap. Rendered: ``OPENBLAS_NUM_THREADS=1 python tools/bench_swarm.py
#: scenarios/paper-100.yaml --spawn fork`` prints per-agent peak PSS median 14.4 MB (USS 13.1; one
#: agent of 100 at 77 MB; 14.4-14.9 MB over four such runs) and a swarm total of 1538 MB for 102
#: processes, against this table's estimate of 320 + 100 x 17 = 2020 MB. Synthetic: the 500-UAV swarm (``uavrel swarm up
#: scenarios/synthetic-500.yaml``, sampled from smaps_rollup during its iterations: PSS median
#: 13.0 MB, max 13.2, USS 12.8). A forked agent's PSS includes its share of the launcher's pages,
#: which grows as the swarm shrinks: both figures allow about 2-3 MB for it.
FORK_AGENT_PSS_MB = {"rendered": 17.0, "synthetic": 16.0}
#: The launcher's and the scheduler's peak PSS (MB): 207 and 101-119 MB at rendered paper-100, in
#: either spawn mode (131 and 80-84 MB at 10 and 20 UAVs).
BASE_MB = 320.0
#: The share of the available memory a swarm may plan to use (the rest: page cache, the OS, others).
USABLE = 0.9


class MemoryGuardError(RuntimeError):
    """The swarm would not fit; the message is one line with the estimate and what is available."""


def available_mb(meminfo: Path = Path("/proc/meminfo")) -> float | None:
    """``MemAvailable`` in MB (None where the kernel does not say)."""
    try:
        for line in meminfo.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        pass                    # no readable /proc/meminfo: ask sysconf below instead
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError):
        return None


def agent_mb(scenario: Scenario, spawn: str = "fork") -> float:
    """The measured peak PSS of one agent of the scenario's front end and spawn mode (MB)."""
    table = FORK_AGENT_PSS_MB if spawn == "fork" else AGENT_PSS_MB
    return table[scenario.sensors.common_view.front_end]


def swarm_mb(scenario: Scenario, n_local: int, spawn: str = "fork") -> float:
    """Estimated peak memory of a swarm that starts ``n_local`` agents on this host (MB)."""
    return BASE_MB + agent_mb(scenario, spawn) * n_local


def check_fits(scenario: Scenario, n_local: int, available: float | None = None, spawn: str = "fork") -> None:
    """:class:`MemoryGuardError` when the swarm's estimate exceeds :data:`USABLE` of the available
    memory (``available`` in MB; default: this machine's, and no check where it is unknown)."""
    avail = available_mb() if available is None else available
    if avail is None:
        return
    need = swarm_mb(scenario, n_local, spawn)
    if need > USABLE * avail:
        front = scenario.sensors.common_view.front_end
        raise MemoryGuardError(
            f"{n_local} {front} agents need about {need / 1024:.1f} GiB ({n_local} x "
            f"{agent_mb(scenario, spawn):.0f} MB per {spawn}ed agent + {BASE_MB:.0f} MB for the launcher and scheduler); this machine has {avail / 1024:.1f} GiB available. Start "
            f"fewer UAVs here (--local, the rest with `uavrel agent` on other hosts) or pass --no-memory-check")
