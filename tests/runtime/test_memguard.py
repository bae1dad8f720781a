"""The memory guard refuses a swarm that does not fit, before anything exists."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from uavrel.runtime import memguard
from uavrel.runtime.memguard import MemoryGuardError, check_fits, swarm_mb
from uavrel.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = ROOT / "scenarios" / "quickstart.yaml"


def test_the_estimate_grows_with_the_agents_started_here_and_their_front_end() -> None:
    s = load_scenario(QUICKSTART, ["n_uavs=100"])
    synth = load_scenario(QUICKSTART, ["n_uavs=100", "sensors.common_view.front_end=synthetic"])
    assert swarm_mb(s, 100, "exec") == memguard.BASE_MB + 100 * memguard.AGENT_PSS_MB["rendered"]
    assert swarm_mb(s, 100, "fork") == memguard.BASE_MB + 100 * memguard.FORK_AGENT_PSS_MB["rendered"]
    assert swarm_mb(s, 100) == swarm_mb(s, 100, "fork")                     # the default spawn mode
    assert swarm_mb(s, 100, "fork") < swarm_mb(s, 100, "exec")            # forked agents share pages
    assert swarm_mb(s, 10) < swarm_mb(s, 100)           # --local: only these are spawned here
    assert swarm_mb(synth, 100) < swarm_mb(s, 100)


def test_a_swarm_that_does_not_fit_is_refused_in_one_line_with_the_numbers() -> None:
    s = load_scenario(QUICKSTART, ["n_uavs=100"])
    need = swarm_mb(s, 100)
    check_fits(s, 100, available=need / memguard.USABLE + 1.0)       # fits
    with pytest.raises(MemoryGuardError) as exc:
        check_fits(s, 100, available=need / memguard.USABLE - 1.0)
    msg = str(exc.value)
    assert "\n" not in msg and "GiB" in msg and "100 rendered agents" in msg and "--no-memory-check" in msg


def test_available_memory_is_read_from_meminfo(tmp_path: Path) -> None:
    p = tmp_path / "meminfo"
    p.write_text("MemTotal:       25165824 kB\nMemAvailable:   20971520 kB\n")
    assert memguard.available_mb(p) == 20480.0


@pytest.mark.parametrize("spawn", ["exec", "fork"])
def test_swarm_up_refuses_a_swarm_that_does_not_fit_before_creating_anything(tmp_path: Path, spawn: str,
                                                                             monkeypatch) -> None:
    """1000 rendered agents, exec'd or forked (the scenario's largest swarm), on a machine with
    8 GiB available (they need about 118 GiB exec'd and 17 GiB forked)."""
    from typer.testing import CliRunner

    from uavrel.cli import app
    from uavrel.cli.common import UserError

    n = 1000
    monkeypatch.setattr(memguard, "available_mb", lambda: 8192.0)

    def must_not_start(*_a, **_k):                 # were the guard to let it through
        raise AssertionError("the swarm was started")

    monkeypatch.setattr("uavrel.swarm.run_swarm", must_not_start)
    out = tmp_path / "run"
    r = CliRunner().invoke(app, ["swarm", "up", str(QUICKSTART), "--set", f"n_uavs={n}", "-q", "--out", str(out),
                                 "--spawn", spawn])
    # the user error that the console entry point prints as one line with exit code 2 (next test)
    assert isinstance(r.exception, UserError), r.exception
    err = str(r.exception)
    assert "\n" not in err and f"{n} rendered agents need about" in err
    assert f"per {spawn}ed agent" in err and "8.0 GiB available" in err
    assert not out.exists()         # no run directory, so no process was started


def test_a_machine_too_small_for_the_largest_swarm_refuses_it_from_the_command_line(tmp_path: Path) -> None:
    """The same through a real process and this machine's own MemAvailable (1000 exec'd rendered
    agents need about 118 GiB)."""
    n = 1000
    avail = memguard.available_mb()
    s = load_scenario(QUICKSTART, [f"n_uavs={n}"])
    if avail is None or swarm_mb(s, n, "exec") <= memguard.USABLE * avail:
        pytest.skip(f"this machine holds a {n}-UAV exec'd rendered swarm")
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "uavrel.cli", "swarm", "up", str(QUICKSTART), "--set", f"n_uavs={n}",
                        "-q", "--out", str(out), "--spawn", "exec"], capture_output=True, text=True, timeout=120,
                       cwd=ROOT)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and f"{n} rendered agents need about" in r.stderr
    assert not out.exists()
