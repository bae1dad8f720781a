"""A seeded random fault schedule on a real swarm, checked on the recorded traces (issue 15, item 5).

``uavrel.faults.fault_schedule(seed, ...)`` draws the faults (SIGKILL, SIGSTOP past the lease
then SIGCONT, a loss burst realised as a ``network.loss`` override); the driver below applies
them (``swarm_helpers.apply_faults``) to a reduced quickstart swarm, by PID only (the scheduler's
register records and sched.json, via ``swarm_helpers.run_pids``), and
``uavrel.faults.check_run`` checks what the run recorded: no message lost without a recorded
cause, no false ``converged``, no orphan (checked before the clean-up ends whatever is left). CI
runs 2 seeds; the
slow test runs 20 (``.venv/bin/python -m pytest -m slow tests/test_fault_schedule.py -s``
prints the counts). The checker itself is tested on hand-made traces.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from swarm_helpers import QUICKSTART, apply_faults, finish, kill_recorded, kill_run, run_pids, sched_events, start

from uavrel.faults import Fault, check_run, fault_schedule, loss_stats, scenario_overrides, violation_kind
from uavrel.scenario import load_scenario, scenario_to_yaml
from uavrel.world.truth import World

REDUCED = ["--set", "n_uavs=7", "--set", "estimation.max_rounds=15"]
N_UAVS = 7
LEASE_MS = 1000
#: the faults fall in the first DURATION_S after all_ready (a clean reduced run's phases take ~0.5 s)
DURATION_S = 0.6


def run_with_faults(seed: int, out: Path) -> tuple[list[Fault], int, str]:
    """Run the reduced swarm with seed ``seed``'s schedule; returns the faults as applied (with
    their wall-clock times), the launcher's exit code and its stderr."""
    faults = fault_schedule(seed, N_UAVS, DURATION_S, lease_ms=LEASE_MS)
    launcher = start(["swarm", "up", str(QUICKSTART), "--out", str(out), "-q", *REDUCED, "--lease-ms",
                      str(LEASE_MS), "--phase-timeout", "20", *scenario_overrides(faults)])
    try:
        wait_for_ready(out, launcher)
        applied = apply_faults(faults, launcher, run_pids(out))
        res = finish(launcher, 120, out)
    except BaseException:
        kill_run(launcher, out)
        raise
    # the launcher has stopped and reaped its children; whatever still runs is an orphan, which
    # check_run must see before the caller's clean-up (kill_run) ends it
    return applied, res.returncode, res.stderr


def wait_for_ready(run: Path, launcher) -> None:
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if any(e["ev"] == "all_ready" for e in sched_events(run)):
            return
        assert launcher.poll() is None, f"launcher exited with {launcher.returncode} before all_ready"
        time.sleep(0.02)
    raise AssertionError("timed out waiting for all agents ready")


def one_seed(seed: int, tmp_path: Path) -> dict:
    run = tmp_path / f"seed{seed}"
    faults, rc, err = run_with_faults(seed, run)
    try:
        violations = check_run(run, faults, exit_code=rc)
    finally:
        kill_recorded(run)
    assert "Traceback" not in err, err
    s = json.loads((run / "summary.json").read_text())
    return {"seed": seed, "rc": rc, "converged": s["converged"], "verdict": s.get("verdict"),
            "faults": [f.describe() + ("" if f.applied_ns else " (not applied: run over)") for f in faults],
            "drops": loss_stats(run), "violations": violations}


def _report(rows: list[dict]) -> dict[str, int]:
    counts = {"false_converged": 0, "unexplained_losses": 0, "orphans": 0, "other": 0}
    for r in rows:
        print(f"seed {r['seed']}: rc {r['rc']} converged {r['converged']} ({r['verdict']}); "
              f"faults {r['faults']}; drops {r['drops']}")
        for v in r["violations"]:
            print(f"   VIOLATION {v}")
            counts[violation_kind(v)] += 1
    print("counts:", counts)
    return counts


@pytest.mark.parametrize("seed", [1, 4])
def test_fault_schedule_ci(seed, tmp_path):
    row = one_seed(seed, tmp_path)
    _report([row])
    assert row["violations"] == [], row


@pytest.mark.slow
def test_fault_schedule_20_seeds(tmp_path):
    rows = [one_seed(seed, tmp_path) for seed in range(1, 21)]
    counts = _report(rows)
    assert counts == {"false_converged": 0, "unexplained_losses": 0, "orphans": 0, "other": 0}, counts


# ----------------------------------------------------------------- the checker on hand-made traces
def _write(path: Path, recs: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))


def _hand_run(tmp_path: Path, *, converged: bool, lose: bool, stop_reasons: dict[int, str] | None = None,
              dead: tuple[int, ...] = ()) -> tuple[Path, int, int]:
    """A 7-UAV run dir: UAV a sends one state in phase 1; every other UAV receives it (or, with
    ``lose``, UAV b has no record of it); each UAV has a final record."""
    run = tmp_path / "hand"
    sc = load_scenario(QUICKSTART, ["n_uavs=7", "network.loss=0"])
    run.mkdir()
    (run / "scenario.yaml").write_text(scenario_to_yaml(sc))
    comm = World(sc).comm_neighbours(0)
    a = 1
    b = min(comm[a])
    t = 1_000_000_000
    sched = [{"ev": "all_ready", "w_ns": t}, {"ev": "phase", "w_ns": t + 100, "phase": 1, "kind": "iterate"}]
    sched += [{"ev": "dead", "w_ns": t + 50, "uav": u, "cause": "died", "phase": 1} for u in dead]
    _write(run / "trace" / "scheduler.jsonl", sched)
    reasons = stop_reasons or {}
    for i in range(1, 8):
        recs = [{"ev": "start", "w_ns": t, "uav": i}]
        if i == a:
            recs.append({"ev": "sent", "w_ns": t + 10, "uav": a, "type": "state", "seq": 1, "phase": 1, "bytes": 40})
        elif not (lose and i == b) and i not in dead:
            ev = {"ev": "recv", "uav": i} if i in comm[a] else {"ev": "drop", "uav": i, "cause": "out_of_range"}
            recs.append({**ev, "w_ns": t + 20, "src": a, "seq": 1, "phase": 1, "type": "state"})
        if i not in dead:
            recs.append({"ev": "final", "w_ns": t + 200, "uav": i, "stop_reason": reasons.get(i, "threshold")})
        _write(run / "trace" / f"uav-{i:03d}.jsonl", recs)
    stops = {str(i): ("died" if i in dead else reasons.get(i, "threshold")) for i in range(1, 8)}
    (run / "summary.json").write_text(json.dumps({"converged": converged, "stop_reasons": stops}))
    (run / "processes.json").write_text(json.dumps({"pids": {}}))
    return run, a, b


def test_checker_clean_hand_run_has_no_violation(tmp_path):
    run, _, _ = _hand_run(tmp_path, converged=True, lose=False)
    assert check_run(run, [], exit_code=0) == []


def test_checker_flags_a_lost_message_without_cause(tmp_path):
    run, a, b = _hand_run(tmp_path, converged=True, lose=True)
    v = check_run(run, [])
    assert len(v) == 1 and v[0].startswith("unexplained loss") and f"UAV {a}'s" in v[0] and f"at UAV {b}" in v[0]


def test_checker_excuses_a_receiver_killed_before_the_phase_ended(tmp_path):
    run, a, b = _hand_run(tmp_path, converged=False, lose=True)
    kill = Fault("kill", 0.0, uav=b, applied_ns=1_000_000_050)
    assert [x for x in check_run(run, [kill]) if x.startswith("unexplained")] == []


def test_checker_flags_converged_with_5_of_7_killed(tmp_path):
    """The summary says converged (and even lists the victims as alive): 2 of 7 left, 4 needed."""
    run, _, _ = _hand_run(tmp_path, converged=True, lose=False)
    kills = [Fault("kill", 0.0, uav=u, applied_ns=1_000_000_150) for u in range(3, 8)]      # before their finals
    v = check_run(run, kills, exit_code=0)
    assert any(x.startswith("false converged: 2 of 7") for x in v), v
    assert sum(x.startswith("UAV ") and "SIGKILLed" in x for x in v) == 5
    # killed after their final records: the run was over for them, the verdict stands
    late = [replace(f, applied_ns=1_000_000_300) for f in kills]
    assert check_run(run, late, exit_code=0) == []


def test_checker_flags_converged_without_quorum_from_traces(tmp_path):
    """No faults, but the agents' own finals say only 3 hold an estimate (the 60 % loss case)."""
    run, _, _ = _hand_run(tmp_path, converged=True, lose=False,
                          stop_reasons={i: "uninitialised" for i in range(4, 8)})
    v = check_run(run, [], exit_code=0)
    assert any(x.startswith("false converged: 3 of 7") for x in v), v


def test_checker_flags_an_orphan_and_an_exit_code(tmp_path):
    run, _, _ = _hand_run(tmp_path, converged=False, lose=False)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "agents.uav"])
    try:
        (run / "processes.json").write_text(json.dumps({"pids": {"uav-001": child.pid}}))
        v = check_run(run, [], exit_code=0)
    finally:
        child.kill()
        child.wait()
    assert any(x.startswith("exit code 0 but converged=False") for x in v), v
    assert any(x.startswith(f"orphan: uav-001 (pid {child.pid})") for x in v), v
    assert check_run(run, [], exit_code=1) == []


def test_schedule_is_seeded_and_bounded():
    assert fault_schedule(3, 7, 0.6) == fault_schedule(3, 7, 0.6)
    kinds = set()
    for seed in range(1, 21):
        fs = fault_schedule(seed, 7, 0.6)
        victims = [f.uav for f in fs if f.uav is not None]
        assert len(victims) == len(set(victims)) and 1 <= len(victims) <= 4
        assert all(0 <= f.at_s < 0.6 for f in fs)
        assert all(f.hold_s > LEASE_MS / 1e3 for f in fs if f.kind == "pause")
        kinds |= {f.kind for f in fs}
    assert kinds == {"kill", "pause", "loss"}
