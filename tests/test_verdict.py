"""An honest verdict (docs/RUNTIME.md "Verdict and exit codes"), in both executors.

``converged`` only when a quorum -- more than half of the UAVs -- is alive to the end with an
estimate of its own and every alive UAV stopped by the rule; the summary names the crashed,
dropped and undetermined UAVs; a UAV frozen past its lease and back is told it was dropped.
"""

from __future__ import annotations

import json
import os
import signal

from swarm_helpers import (QUICKSTART, SCENARIOS, finish, kill_run, pid_alive, run_pids, sched_events, start, summary,
                           uavrel, wait_for)

from uavrel.trace import read_trace


def test_verdict_rule():
    from uavrel.verdict import verdict

    ok = {1: "root", 2: "threshold", 3: "threshold", 4: "lti_guess"}
    assert verdict(ok, 4) == (True, "")
    # every survivor gone: all() over nobody was True
    conv, why = verdict({i: "died" for i in range(1, 11)}, 10)
    assert not conv and "no quorum: 0 of 10" in why
    # only the root has an estimate (the 60 % loss case)
    conv, why = verdict({1: "root", **{i: "uninitialised" for i in range(2, 8)}, 8: "lti_guess"}, 8)
    assert not conv and "no quorum" in why
    # a quorum, but one alive UAV hit the round limit
    conv, why = verdict({1: "root", 2: "threshold", 3: "round_limit"}, 3)
    assert not conv and "3" in why and "round limit" in why
    # a crashed minority does not spoil a quorum
    assert verdict({1: "root", 2: "threshold", 3: "threshold", 4: "died", 5: "dropped"}, 5)[0]


def test_sim_60_percent_loss_is_not_converged(tmp_path):
    """At 60 % loss one UAV of 10 (the root) holds an estimate: it was 'converged True', exit 0."""
    run = tmp_path / "run"
    res = uavrel(["sim", str(SCENARIOS / "synthetic-quickstart.yaml"), "--set", "network.loss=0.6",
                  "--out", str(run), "-q"], 120)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "no quorum" in res.stderr and "Traceback" not in res.stderr
    s = summary(run)
    assert s["converged"] is False and s["quorum"]["met"] is False
    assert s["quorum"]["alive_estimated"] < s["quorum"]["needed"] == 6
    assert s["crashed"] == [] and s["dropped"] == [] and len(s["undetermined"]) >= 5


def test_swarm_most_agents_killed_is_not_converged(tmp_path):
    """All agents but the root's SIGKILLed mid-run: the launcher said 'converged True' and exited 0."""
    run = tmp_path / "run"
    launcher = start(["swarm", "up", str(QUICKSTART), "--out", str(run), "-q", "--set", "n_uavs=6",
                      "--set", "estimation.stop_rel_tol=1e-6", "--set", "estimation.min_rounds=8"])
    try:
        wait_for(lambda: any(e["ev"] == "phase" and e["kind"] == "iterate" for e in sched_events(run)), 90,
                  "the first iteration phase")
        pids = run_pids(run)
        for i in range(2, 7):
            os.kill(pids[f"uav-{i:03d}"], signal.SIGKILL)
        res = finish(launcher, 120, run)
    finally:
        kill_run(launcher, run)
    assert res.returncode == 3, res.stdout + res.stderr
    assert "no quorum" in res.stderr and "Traceback" not in res.stderr
    s = summary(run)
    assert s["converged"] is False and s["quorum"] == {"needed": 4, "alive_estimated": 1, "met": False}
    assert s["crashed"] == list(range(2, 7)) and s["dropped"] == []
    assert s["swarm"]["dead"] == list(range(2, 7))
    assert [n for n, p in pids.items() if pid_alive(p)] == []


def test_swarm_frozen_past_lease_is_told_it_was_dropped(tmp_path):
    """SIGSTOP past the lease: dropped; on SIGCONT it followed the run as a ghost, reported 'running'.
    Now the scheduler repeats the drop to it, it exits (code 4) and the summary says dropped."""
    run = tmp_path / "run"
    victim = 4
    launcher = start(["swarm", "up", str(QUICKSTART), "--out", str(run), "-q", "--lease-ms", "1000",
                      "--phase-timeout", "20", "--set", "n_uavs=6", "--set", "estimation.stop_rel_tol=1e-6",
                      "--set", "estimation.min_rounds=30"])
    try:
        wait_for(lambda: any(e["ev"] == "phase" and e["kind"] == "iterate" for e in sched_events(run)), 90,
                  "the first iteration phase")
        pid = run_pids(run)[f"uav-{victim:03d}"]
        os.kill(pid, signal.SIGSTOP)
        try:
            wait_for(lambda: any(e["ev"] == "dead" and e["uav"] == victim for e in sched_events(run)), 30,
                      "the scheduler to drop the frozen UAV")
        finally:
            os.kill(pid, signal.SIGCONT)
        res = finish(launcher, 120, run)
    finally:
        kill_run(launcher, run)
    assert res.returncode == 0, res.stdout + res.stderr
    s = summary(run)
    assert s["stop_reasons"][str(victim)] == "dropped"
    assert s["dropped"] == [victim] and s["crashed"] == []
    assert s["converged"] and s["quorum"]["met"]
    procs = json.loads((run / "processes.json").read_text())
    assert procs["returncodes"][f"uav-{victim:03d}"] == 4          # EXIT_DROPPED, by itself
    assert f"uav-{victim:03d}" not in procs["stopped_by_launcher"]
    recs = list(read_trace(run / "trace" / f"uav-{victim:03d}.jsonl"))
    assert recs[-1]["ev"] == "exit" and recs[-1]["reason"] == "dropped by the scheduler"
    assert not any(r["ev"] == "final" for r in recs)
