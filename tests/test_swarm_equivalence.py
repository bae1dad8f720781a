"""The wire must not change the maths: `uavrel swarm up` == `uavrel sim` (DESIGN.md).

Same scenario, seed and scheme -> the same final states (1e-6 m, 1e-6 rad), the same
radio packet counts and the same (modelled) virtual times, for RIPPLE, parallel and
sequential. A reduced quickstart (fewer UAVs, fewer rounds) keeps CI time low; the three
swarms run at the same time on this host, which also shows that concurrent swarms do not
interfere. The full quickstart is the slow variant.

Every test runs under both spawn modes of ``swarm up`` (``--spawn fork``: agents forked from the
launcher, uavrel/runtime/zygote.py; ``--spawn exec``: one interpreter each): the reduced quickstart
under both in CI, the other regimes under the default (fork) in CI and under exec with ``-m slow``.
"""

from __future__ import annotations

import json

import pytest

from swarm_helpers import QUICKSTART, SCENARIOS, events, finish, pid_alive, start, state_gap, summary

REDUCED = ["--set", "n_uavs=7", "--set", "estimation.max_rounds=15"]
SCHEMES = ["ripple", "parallel", "sequential"]
BOTH = pytest.mark.parametrize("spawn", ["fork", "exec"])
#: fork in CI, exec only with -m slow
DEFAULT_IN_CI = pytest.mark.parametrize("spawn", ["fork", pytest.param("exec", marks=pytest.mark.slow)])


def _packets(run):
    evs = events(run)
    sent = sorted((e["uav"], e["type"], e["seq"], e["phase"], e["bytes"]) for e in evs if e["ev"] == "sent")
    recv = sorted((e["uav"], e["src"], e["seq"]) for e in evs if e["ev"] == "recv")
    return sent, recv


def _run_all(tmp_path, extra, spawn):
    procs = {}
    for scheme in SCHEMES:
        procs[("sim", scheme)] = start(["sim", str(QUICKSTART), "--scheme", scheme, "--out",
                                        str(tmp_path / f"sim-{scheme}"), "-q", *extra])
        procs[("swarm", scheme)] = start(["swarm", "up", str(QUICKSTART), "--scheme", scheme, "--out",
                                          str(tmp_path / f"swarm-{scheme}"), "-q", "--spawn", spawn, *extra])
    return {k: finish(p, 240) for k, p in procs.items()}


def _check(tmp_path, results, scheme, spawn):
    r1, r2 = results[("sim", scheme)], results[("swarm", scheme)]
    assert r1.returncode in (0, 1), r1.stderr
    assert r2.returncode == r1.returncode, r2.stdout + r2.stderr
    a, b = summary(tmp_path / f"sim-{scheme}"), summary(tmp_path / f"swarm-{scheme}")
    dt, dr = state_gap(a, b)
    assert dt <= 1e-6 and dr <= 1e-6, (scheme, dt, dr)
    assert a["packets"] == b["packets"] and a["bytes"] == b["bytes"]
    assert (a["rounds"], a["converged"]) == (b["rounds"], b["converged"])
    # the modelled compute clock charges the same steps the same time in both (uavrel/workmeter.py)
    for k in ("lti_virtual_time_ms", "iteration_virtual_time_ms", "iteration_virtual_time_physical_ms",
              "iteration_virtual_time_paper_ms"):
        assert a[k] == pytest.approx(b[k], rel=1e-9), (scheme, k, a[k], b[k])
    s1, v1 = _packets(tmp_path / f"sim-{scheme}")
    s2, v2 = _packets(tmp_path / f"swarm-{scheme}")
    assert s1 == s2 and v1 == v2 and len(s1) > 0
    assert b["executor"] == "swarm" and b["swarm"]["dead"] == [] and b["swarm"]["spawn"] == spawn
    procs = json.loads((tmp_path / f"swarm-{scheme}" / "processes.json").read_text())
    assert len(procs["pids"]) == b["n_uavs"] + 1 and not any(pid_alive(p) for p in procs["pids"].values())


@BOTH
def test_swarm_equals_sim_three_schemes_at_once(tmp_path, spawn):
    results = _run_all(tmp_path, REDUCED, spawn)
    for scheme in SCHEMES:
        _check(tmp_path, results, scheme, spawn)


@pytest.mark.slow
@BOTH
def test_swarm_equals_sim_full_quickstart(tmp_path, spawn):
    results = _run_all(tmp_path, [], spawn)
    for scheme in SCHEMES:
        _check(tmp_path, results, scheme, spawn)


@DEFAULT_IN_CI
def test_swarm_equals_sim_coarse_variant(tmp_path, spawn):
    """The two-level correction (cup / cdown radio messages, sync phases) runs the same in both,
    with several coarse cells (60 m at quickstart's scale), the staggered grid and the history
    directions."""
    from uavrel.schemes.variants import variant_overrides
    extra = REDUCED + [a for o in [*variant_overrides("fine+hist+polish"), "estimation.coarse_cell_m=60"]
                       for a in ("--set", o)]
    label = "ripple-coarse"
    procs = {("sim", label): start(["sim", str(QUICKSTART), "--scheme", "ripple", "--out",
                                    str(tmp_path / f"sim-{label}"), "-q", *extra]),
             ("swarm", label): start(["swarm", "up", str(QUICKSTART), "--scheme", "ripple", "--out",
                                      str(tmp_path / f"swarm-{label}"), "-q", "--spawn", spawn, *extra])}
    results = {k: finish(p, 240) for k, p in procs.items()}
    _check(tmp_path, results, label, spawn)
    a = summary(tmp_path / f"sim-{label}")
    assert a["packets"]["sync_total"] > 0 and a["sync"] == summary(tmp_path / f"swarm-{label}")["sync"]
    assert max(d["cells"] for d in a["sync"]["decisions"]) > 1


@DEFAULT_IN_CI
def test_swarm_equals_sim_with_lti_frames(tmp_path, spawn):
    """LTI frames (estimation.lti_frames) over the wire: on quickstart seed 6 UAV 8 sees one anchor
    and nothing else, roots a frame, and has it fixed; the FrameFix flood ('fix' radio packets)
    runs the same in both executors."""
    extra = ["--seed", "6", "--set", "estimation.lti_frames=true"]
    label = "ripple-frames"
    procs = {("sim", label): start(["sim", str(QUICKSTART), "--out", str(tmp_path / f"sim-{label}"), "-q", *extra]),
             ("swarm", label): start(["swarm", "up", str(QUICKSTART), "--out", str(tmp_path / f"swarm-{label}"),
                                      "-q", "--spawn", spawn, *extra])}
    results = {k: finish(p, 240) for k, p in procs.items()}
    _check(tmp_path, results, label, spawn)
    a = summary(tmp_path / f"sim-{label}")
    assert a["packets"]["fix_total"] > 0 and a["packets"]["init_per_uav_mean"] == 1.0
    assert any("frame-root>fixed" in m for m in a["init_methods"].values())


@DEFAULT_IN_CI
def test_swarm_equals_sim_in_the_paper_regime(tmp_path, spawn):
    """paper-5: formation flight, scheduled UWB partners and RIPPLE layers over the measurement
    neighbours (every UAV hears every other over the radio) -- the same in both executors."""
    label = "ripple-paper5"
    scen = str(SCENARIOS / "paper-5.yaml")
    procs = {("sim", label): start(["sim", scen, "--out", str(tmp_path / f"sim-{label}"), "-q"]),
             ("swarm", label): start(["swarm", "up", scen, "--out", str(tmp_path / f"swarm-{label}"), "-q",
                                      "--spawn", spawn])}
    results = {k: finish(p, 240) for k, p in procs.items()}
    _check(tmp_path, results, label, spawn)
    a = summary(tmp_path / f"sim-{label}")
    assert a["n_determined"] == a["n_uavs"] == 5


def test_swarm_equals_sim_with_gnss_priors_and_dropout(tmp_path):
    """GNSS fixes (initial values and priors) and per-type dropout reach every agent through the
    scenario the scheduler sends, and the swarm ends where the in-process executor does."""
    extra = REDUCED + [a for o in ("sensors.gnss.n_uavs=3", "sensors.gnss.prior=true", "sensors.uwb.dropout=0.2",
                                   "sensors.common_view.dropout=0.2", "sensors.detection.dropout=0.2")
                       for a in ("--set", o)]
    label = "ripple-gnss-dropout"
    procs = {("sim", label): start(["sim", str(QUICKSTART), "--out", str(tmp_path / f"sim-{label}"), "-q", *extra]),
             ("swarm", label): start(["swarm", "up", str(QUICKSTART), "--out", str(tmp_path / f"swarm-{label}"),
                                      "-q", *extra])}
    results = {k: finish(p, 240) for k, p in procs.items()}
    _check(tmp_path, results, label, "fork")         # swarm up's default spawn mode
    a, b = summary(tmp_path / f"sim-{label}"), summary(tmp_path / f"swarm-{label}")
    assert a["sensors"] == b["sensors"] and a["sensors"]["gnss"]["use"] == "initial values + priors"
    assert len(a["sensors"]["gnss"]["uavs"]) == 3
