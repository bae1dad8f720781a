"""Multi-host, exercised: part of the swarm runs in its own network namespace.

The test makes a network namespace and a veth pair (10.213.X.1 on the host side, .2
inside). ``uavrel swarm up --local 1-4 --listen tcp/10.213.X.1:0`` starts the scheduler
(router) and UAVs 1-4 on the "first host"; inside the namespace a second router-mode
process (``agents.router``) links to the scheduler's router over the veth, and UAVs 5-7
are its clients on the namespace's own loopback. The run must converge with the same
result as the single-host reference (``uavrel sim``). Skips where ``ip netns`` is not
available or not permitted.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from swarm_helpers import ENV, QUICKSTART, finish, kill_run, netns_host, start, state_gap, summary, uavrel, wait_json

pytestmark = pytest.mark.netns

ARGS = ["--set", "n_uavs=7"]


@pytest.fixture
def netns():
    with netns_host(subnet=213) as host:
        yield host.ns, host.host_ip


def test_two_hosts_over_veth_converge_like_one(tmp_path, netns):
    ns, host_ip = netns
    run = tmp_path / "swarm"
    launcher = start(["swarm", "up", str(QUICKSTART), "--out", str(run), "-q", "--local", "1-4",
                      "--listen", f"tcp/{host_ip}:0", *ARGS])
    remote: list[subprocess.Popen] = []
    try:
        info = wait_json(run / "sched.json", 60, [launcher])
        far = [x for x in info["locators"] if host_ip in x]
        assert far, info
        router = subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, "-m", "agents.router", "--connect",
                                   far[0], "--locator-file", str(tmp_path / "router-b.json"), "--no-parent-watch",
                                   "--credentials", str(run / "auth" / "router.json")],
                                  env=ENV, start_new_session=True)
        remote.append(router)
        rinfo = wait_json(tmp_path / "router-b.json", 30, [router])
        loc_b = [x for x in rinfo["locators"] if "127.0.0.1" in x][0]
        for i in (5, 6, 7):
            remote.append(subprocess.Popen(
                ["ip", "netns", "exec", ns, sys.executable, "-m", "agents.uav", "--run-id", info["run_id"],
                 "--uav", str(i), "--connect", loc_b, "--run-dir", str(run), "--no-parent-watch"],
                env=ENV, start_new_session=True))
        res = finish(launcher, 180)
        for p in remote[1:]:
            assert p.wait(timeout=20) == 0
    finally:
        for p in [launcher, *remote]:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait(5)
        kill_run(launcher, run)      # its local agents, should it have died before stopping them
    assert res.returncode == 0, res.stdout + res.stderr
    ref = tmp_path / "sim"
    r = uavrel(["sim", str(QUICKSTART), "--out", str(ref), "-q", *ARGS])
    assert r.returncode == 0, r.stderr
    a, b = summary(ref), summary(run)
    dt, dr = state_gap(a, b)
    assert dt <= 1e-6 and dr <= 1e-6
    assert a["packets"] == b["packets"]
    # the remote agents really were on the other side: their registrations came over the routers
    sched = [json.loads(x) for x in (run / "trace" / "scheduler.jsonl").read_text().splitlines()]
    assert sorted(e["uav"] for e in sched if e["ev"] == "register") == list(range(1, 8))
