"""Network partitions between two hosts in the seeded fault schedule (issue 15, item 5).

The run spans two "hosts" as in tests/test_swarm_multihost.py: the scheduler (the run's router)
and UAVs 1-4 here, a router and UAVs 5-7 in a network namespace joined by a veth pair, every
session authenticated with the run's credentials. ``uavrel.faults.fault_schedule(seed, ...,
far=(5, 6, 7))`` adds 1-2 partitions to the process faults and loss burst, which
``swarm_helpers.apply_faults`` realises by taking the veth link down (``ip link set DEV down``)
and up again after ``hold_s``: some holds are shorter than the lease (the link survives; what
crossed it arrives late), some longer (the far router's link times out, and the scheduler traces
the far UAVs ``dead`` when the link comes back). ``uavrel.faults.check_run`` then checks the
recorded run: no message lost without a recorded cause, no false ``converged``, and no orphan
(the launcher's children and the far host's processes, by PID).

CI runs one seed whose schedule has a short and a long partition; ``-m slow`` runs 20
(``.venv/bin/python -m pytest -m slow -s tests/test_fault_partition.py`` prints every run, the
partitions' outcomes and the counts). The checker's partition logic is tested on hand-made traces.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarm_helpers import (QUICKSTART, apply_faults, finish, kill_run, netns_host, run_pids, sched_events, start,
                           start_far_host, stop_procs)

from uavrel.faults import (LONG_PARTITION_MARGIN_S, SHORT_PARTITION, Fault, check_run, fault_schedule, ghosts, violation_kind,
                           loss_stats, partition_outcomes, scenario_overrides)
from uavrel.scenario import load_scenario, scenario_to_yaml
from uavrel.world.truth import World

REDUCED = ["--set", "n_uavs=7", "--set", "estimation.max_rounds=15"]
N_UAVS = 7
FAR = (5, 6, 7)
LEASE_MS = 1000
#: the faults fall in the first DURATION_S after all_ready (a clean reduced run's phases take ~0.5 s)
DURATION_S = 0.6
#: a far agent exits at its repeated drop, at stop, or 10 s after the scheduler's token went away
FAR_EXIT_S = 15.0
#: the CI seed: a partition of 0.18 s at the start, a kill of far UAV 7, then a partition of 1.70 s
CI_SEED = 851


def run_two_hosts(seed: int, tmp: Path, host) -> dict:
    """Seed ``seed``'s schedule on the two-host swarm; checks the run and returns a report row."""
    run, work = tmp / f"seed{seed}", tmp / f"far{seed}"
    work.mkdir()
    faults = fault_schedule(seed, N_UAVS, DURATION_S, lease_ms=LEASE_MS, far=FAR)
    launcher = start(["swarm", "up", str(QUICKSTART), "--out", str(run), "-q", "--local", "1-4",
                      "--listen", f"tcp/{host.host_ip}:0", *REDUCED, "--lease-ms", str(LEASE_MS),
                      "--phase-timeout", "20", *scenario_overrides(faults)])
    far = None
    try:
        far = start_far_host(run, host, list(FAR), work, ("--lease-ms", str(LEASE_MS)), launcher)
        wait_ready(run, [launcher, *far.procs()])
        pids = run_pids(run)
        assert all(pids[f"uav-{i:03d}"] == far.agents[i].pid for i in FAR), (pids, far.pids())
        applied = apply_faults(faults, launcher, pids, host)
        res = finish(launcher, 120, run)
        # the far agents end by themselves (stop, their repeated drop, or the scheduler gone);
        # the far router runs until told, so it is stopped here, by PID
        deadline = time.monotonic() + FAR_EXIT_S
        for p in far.agents.values():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass                     # still running: check_run reports it as an orphan
        stop_procs([far.router])
        violations = check_run(run, applied, exit_code=res.returncode, pids=far.pids())
    finally:                             # whatever is left (after a failure), by PID
        if far is not None:
            stop_procs(far.procs())
        kill_run(launcher, run)
    s = json.loads((run / "summary.json").read_text())
    far_out = "".join((work / f"far-uav-{i:03d}.out").read_text() for i in FAR)
    assert "Traceback" not in res.stderr + far_out, res.stderr + far_out
    return {"seed": seed, "rc": res.returncode, "converged": s["converged"], "verdict": s.get("verdict"),
            "faults": [f.describe() + ("" if f.applied_ns else " (not applied: run over)") for f in applied],
            "far_rcs": {i: p.returncode for i, p in far.agents.items()}, "drops": loss_stats(run),
            "partitions": partition_outcomes(run, applied), "ghosts": ghosts(run), "violations": violations}


def wait_ready(run: Path, procs: list) -> None:
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if any(e["ev"] == "all_ready" for e in sched_events(run)):
            return
        for p in procs:
            assert p.poll() is None, f"{p.args} exited with {p.returncode} before all_ready"
        time.sleep(0.02)
    raise AssertionError("timed out waiting for all agents ready")


def report(rows: list[dict]) -> dict[str, int]:
    """Print each run and return the counts: violations by kind; partitions shorter and longer than
    the lease by outcome (``partition_outcomes``); control and radio messages across them."""
    counts = {"false_converged": 0, "unexplained_losses": 0, "orphans": 0, "other": 0,
              "short_far_side_dropped": 0, "short_delayed_far_side_kept": 0, "short_no_phase_waited": 0,
              "long_far_side_dropped": 0, "long_delayed_far_side_kept": 0, "long_no_phase_waited": 0,
              "ctrl_late": 0, "sent_across": 0, "received_late": 0, "lost_with_removed": 0, "ghosts": 0}
    for r in rows:
        print(f"seed {r['seed']}: rc {r['rc']} converged {r['converged']} ({r['verdict']}); far agents' exit "
              f"codes {r['far_rcs']}; dropped UAVs that followed the run to its stop {r['ghosts']}; faults "
              f"{r['faults']}; drops {r['drops']}")
        counts["ghosts"] += len(r["ghosts"])
        for p in r["partitions"]:
            print(f"   partition +{p['at_s']:.2f} s for {p['hold_s']:.2f} s: {p['outcome']} {p['dropped']}; phases "
                  f"waiting [phase, wall ms] {p['waited']}; far control messages delivered after the heal "
                  f"{p['ctrl_late']}; radio sent across {p['sent_across']}: received "
                  f"{p['received']} ({p['late']} after the heal), dropped {p['drops']}, no record with a removed "
                  f"end {p['lost_with_removed']}")
            length = "short" if p["hold_s"] < LEASE_MS / 1e3 else "long"
            counts[f"{length}_" + p["outcome"].replace(",", "").replace(" ", "_")] += 1
            counts["ctrl_late"] += p["ctrl_late"]
            counts["sent_across"] += p["sent_across"]
            counts["received_late"] += p["late"]
            counts["lost_with_removed"] += p["lost_with_removed"]
        for v in r["violations"]:
            print(f"   VIOLATION {v}")
            counts[violation_kind(v)] += 1
    print("counts:", counts)
    return counts


VIOLATION_KEYS = ("false_converged", "unexplained_losses", "orphans", "other")


@pytest.mark.netns
def test_partition_schedule_ci(tmp_path):
    with netns_host() as host:
        row = run_two_hosts(CI_SEED, tmp_path, host)
    report([row])
    assert row["violations"] == [], row["violations"]
    short, long = row["partitions"]
    # the link survived the short partition: the phase in progress waited for the far side's
    # messages and went on with it; the long one cost the far side (but UAV 7, killed before)
    assert short["hold_s"] < LEASE_MS / 1e3 and short["outcome"] == "delayed, far side kept", short
    assert long["hold_s"] > LEASE_MS / 1e3 and long["dropped"] == [5, 6], long


@pytest.mark.netns
@pytest.mark.slow
def test_partition_schedule_20_seeds(tmp_path):
    rows = []
    with netns_host() as host:
        for seed in range(1, 21):
            rows.append(run_two_hosts(seed, tmp_path, host))
    counts = report(rows)
    assert {k: counts[k] for k in VIOLATION_KEYS} == dict.fromkeys(VIOLATION_KEYS, 0), counts
    assert counts["short_delayed_far_side_kept"] > 0 and counts["long_far_side_dropped"] > 0, counts


# ------------------------------------------------------------------- the schedule's partitions
def test_partitions_are_seeded_and_leave_the_other_faults_alone():
    assert fault_schedule(3, 7, 0.6, far=FAR) == fault_schedule(3, 7, 0.6, far=FAR)
    short = long = 0
    for seed in range(1, 21):
        plain = fault_schedule(seed, 7, 0.6)
        fs = fault_schedule(seed, 7, 0.6, lease_ms=LEASE_MS, far=FAR)
        assert [f for f in fs if f.kind != "partition"] == plain       # a stream of their own
        assert not any(f.kind == "partition" for f in plain)
        parts = [f for f in fs if f.kind == "partition"]
        assert 1 <= len(parts) <= 2 and all(f.far == FAR for f in parts)
        assert 0 <= parts[0].at_s < 0.6
        if len(parts) == 2:                                            # one after the other
            assert parts[1].at_s >= parts[0].at_s + parts[0].hold_s - 2e-3
        for f in parts:
            if f.hold_s < LEASE_MS / 1e3:
                short += 1
                assert f.hold_s <= SHORT_PARTITION[1] * LEASE_MS / 1e3 + 1e-3
            else:
                long += 1
                assert f.hold_s >= LEASE_MS / 1e3 + LONG_PARTITION_MARGIN_S[0] - 1e-3
    assert short and long
    with pytest.raises(ValueError):
        fault_schedule(1, 7, 0.6, far=(5, 8))


# ------------------------------------------------------------ the checker on hand-made traces
T = 1_000_000_000          # the hand-made runs' wall clock (ns) at all_ready
MS = 1_000_000


def _write(path: Path, recs: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))


def _comm() -> dict[int, set[int]]:
    return World(load_scenario(QUICKSTART, ["n_uavs=7", "network.loss=0"])).comm_neighbours(0)


def _two_host_run(tmp_path: Path, *, record_at_far: str | None, far_dead: bool, far_final: bool,
                  converged: bool, summary_far: str | None = None) -> tuple[Path, int, int, Fault]:
    """A 7-UAV run over two hosts (5-7 far). Phase 1 runs from +50 to +400 ms; a partition cuts
    5-7 off from +100 to +300 ms; UAV ``a`` (near) sends one state at +150 ms and the far UAVs
    their reports at +200 ms. Every near UAV records ``a``'s message at +350 ms; at its in-range
    far neighbour ``b`` the record is ``record_at_far`` ("recv", a drop cause, or None: no record),
    the other far UAVs record it as received or out of range. ``far_dead``: the scheduler traces
    5-7 dead at +310 ms (phase 1); ``far_final``: 5-7 write final records; ``summary_far``: their
    stop reason in summary.json (default: what the launcher's summary would say)."""
    run = tmp_path / "hand"
    run.mkdir()
    (run / "scenario.yaml").write_text(scenario_to_yaml(load_scenario(QUICKSTART, ["n_uavs=7", "network.loss=0"])))
    comm = _comm()
    a = next(i for i in range(1, 5) if comm[i] & set(FAR))
    b = min(comm[a] & set(FAR))
    part = Fault("partition", 0.1, hold_s=0.2, far=FAR, applied_ns=T + 100 * MS, resumed_ns=T + 300 * MS)
    sched = [{"ev": "all_ready", "w_ns": T}]
    if far_dead:
        sched += [{"ev": "dead", "w_ns": T + 310 * MS, "uav": u, "cause": "died", "phase": 1} for u in FAR]
    sched.append({"ev": "phase", "w_ns": T + 400 * MS, "phase": 1, "kind": "iterate", "wall_ms": 350.0})
    _write(run / "trace" / "scheduler.jsonl", sched)
    stops = {}
    for i in range(1, 8):
        recs = [{"ev": "start", "w_ns": T, "uav": i}]
        msg = {"w_ns": T + 350 * MS, "uav": i, "src": a, "seq": 1, "phase": 1, "type": "state"}
        if i == a:
            recs.append({"ev": "sent", "w_ns": T + 150 * MS, "uav": a, "type": "state", "seq": 1, "phase": 1,
                         "bytes": 40})
        elif i == b:
            if record_at_far == "recv":
                recs.append({"ev": "recv", **msg})
            elif record_at_far is not None:
                recs.append({"ev": "drop", "cause": record_at_far, **msg})
        elif i in comm[a]:
            recs.append({"ev": "recv", **msg})
        else:
            recs.append({"ev": "drop", "cause": "out_of_range", **msg})
        if i in FAR:
            recs.append({"ev": "ctrl", "w_ns": T + 200 * MS, "dir": "tx", "op": "report", "phase": 1})
        if i not in FAR or far_final:
            recs.append({"ev": "final", "w_ns": T + 500 * MS, "uav": i, "stop_reason": "threshold"})
        _write(run / "trace" / f"uav-{i:03d}.jsonl", recs)
        lost = "dropped" if far_dead else "threshold" if far_final else "no_final_record"
        stops[str(i)] = (summary_far or lost) if i in FAR else "threshold"
    (run / "summary.json").write_text(json.dumps({"converged": converged, "stop_reasons": stops}))
    (run / "processes.json").write_text(json.dumps({"pids": {}}))
    return run, a, b, part


def test_checker_explains_a_loss_across_a_partition_by_the_far_side_dropped(tmp_path):
    run, a, b, part = _two_host_run(tmp_path, record_at_far=None, far_dead=True, far_final=False, converged=True)
    assert check_run(run, [part], exit_code=0) == []
    (row,) = partition_outcomes(run, [part])
    assert row["outcome"] == "far side dropped" and row["dropped"] == list(FAR) and row["waited"] == [[1, 350.0]]
    in_range = sum(1 for u in FAR if u != b and u in _comm()[a])
    assert row["sent_across"] == 3 and row["lost_with_removed"] == 1 and row["received"] == in_range
    assert row["drops"] == ({"out_of_range": 2 - in_range} if in_range < 2 else {}) and row["ctrl_late"] == 0


def test_checker_flags_a_loss_across_a_partition_whose_far_side_stayed(tmp_path):
    """The link survived (nobody traced dead) and the message has no record at the far receiver."""
    run, a, b, part = _two_host_run(tmp_path, record_at_far=None, far_dead=False, far_final=True, converged=True)
    v = check_run(run, [part], exit_code=0)
    assert v == [f"unexplained loss: UAV {a}'s state #1 (phase 1) at UAV {b}: no recv and no drop record, and both "
                 f"were alive, sent across the partition at +0.10 s"], v


@pytest.mark.parametrize("record", ["recv", "transport", "stale"])
def test_checker_accepts_late_delivery_or_a_recorded_cause_across_a_partition(tmp_path, record):
    run, _, _, part = _two_host_run(tmp_path, record_at_far=record, far_dead=False, far_final=True, converged=True)
    assert check_run(run, [part], exit_code=0) == []
    (row,) = partition_outcomes(run, [part])
    assert row["outcome"] == "delayed, far side kept" and row["dropped"] == [] and row["ctrl_late"] == 3
    assert row["late"] == (record == "recv") and row["drops"].get(record, 0) == (record != "recv")


def test_checker_counts_a_cut_off_far_side_out_of_the_quorum(tmp_path):
    """5-7 cut off with no final record (the stop never reached them), not traced dead: 4 of 7 near
    UAVs with an estimate is a quorum; a kill on the near side too leaves 3, and converged is false."""
    run, _, _, part = _two_host_run(tmp_path, record_at_far="recv", far_dead=False, far_final=False, converged=True)
    assert check_run(run, [part], exit_code=0) == []
    kill = Fault("kill", 0.0, uav=1, applied_ns=T + 120 * MS)
    v = check_run(run, [part, kill], exit_code=0)
    assert any(x.startswith("false converged: 3 of 7") and "cut off [5, 6, 7]" in x for x in v), v
    # without the partition fault the far UAVs count as alive with no final record: not stopped by the rule
    assert any(x.startswith("false converged: alive UAVs not stopped by the rule") for x in check_run(run, []))


@pytest.mark.parametrize("far_dead", [True, False])
def test_checker_flags_a_summary_that_reports_the_far_side_alive(tmp_path, far_dead):
    run, _, _, part = _two_host_run(tmp_path, record_at_far="recv", far_dead=far_dead, far_final=False,
                                    converged=True, summary_far="threshold")
    v = check_run(run, [part], exit_code=0)
    how = "was traced dead by the scheduler" if far_dead else "was cut off by a partition with no final record"
    assert [x for x in v if "summary reports" in x] == [f"UAV {u} {how} but the summary reports it 'threshold'"
                                                        for u in FAR], v


def test_checker_flags_an_orphan_of_the_far_host(tmp_path):
    run, _, _, part = _two_host_run(tmp_path, record_at_far="recv", far_dead=True, far_final=False, converged=True)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "agents.router"])
    try:
        v = check_run(run, [part], exit_code=0, pids={"far-router": child.pid})
    finally:
        child.kill()
        child.wait()
    assert v == [f"orphan: far-router (pid {child.pid}) still runs after the launcher exited"], v
    assert check_run(run, [part], exit_code=0, pids={"far-router": child.pid}) == []


def test_ghosts_are_dropped_uavs_that_wrote_a_final_record_after_their_drop(tmp_path):
    run, _, _, _ = _two_host_run(tmp_path, record_at_far="recv", far_dead=True, far_final=True, converged=True)
    assert ghosts(run) == list(FAR)
    (tmp_path / "b").mkdir()
    run, _, _, _ = _two_host_run(tmp_path / "b", record_at_far="recv", far_dead=True, far_final=False, converged=True)
    assert ghosts(run) == []
