"""``uavrel sim`` and ``uavrel swarm up`` run one protocol (issue 19): every summary.json field but
the wall times and the executor's name is equal, floats to 1e-9.

CI: a reduced quickstart with 10 % loss, the three schemes at once; and a test-only scheme added
from outside the package (tests/plugins/once_scheme.py, named in ``UAVREL_PLUGINS``) run by both.
By hand (``-m slow``): paper-10, every scheme, model and variant. The swarm's agents are forked
from the launcher (``--spawn fork``, the default) in CI; the loss test and paper-10 also run with
exec'd agents (``--spawn exec``) under ``-m slow``.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import pytest

import swarm_helpers
from swarm_helpers import QUICKSTART, SCENARIOS, finish, start, summary
from summary_compare import summary_diff

from uavrel.schemes.variants import VARIANTS

REDUCED = ["--set", "n_uavs=7", "--set", "estimation.max_rounds=15"]
PLUGINS = Path(__file__).resolve().parent / "plugins"
#: fork in CI, exec too with -m slow
SPAWNS = pytest.mark.parametrize("spawn", ["fork", pytest.param("exec", marks=pytest.mark.slow)])


def _both(tmp_path: Path, scenario: Path, runs: dict[str, list[str]], timeout_s: float = 300,
          at_once: int | None = None, spawn: str = "fork") -> dict:
    """Each configuration of ``runs`` in both executors, ``at_once`` configurations at a time (all
    by default: a swarm of many rendered agents on 2 cores must not wait out its ready timeout)."""
    names = list(runs)
    at_once = at_once or len(names)
    res = {}
    for k in range(0, len(names), at_once):
        procs = {}
        for name in names[k:k + at_once]:
            args = runs[name]
            procs[("sim", name)] = start(["sim", str(scenario), "--out", str(tmp_path / f"sim-{name}"), "-q", *args])
            procs[("swarm", name)] = start(["swarm", "up", str(scenario), "--out", str(tmp_path / f"swarm-{name}"),
                                            "-q", "--spawn", spawn, *args])
        res.update({key: finish(p, timeout_s) for key, p in procs.items()})
    for name in runs:
        r1, r2 = res[("sim", name)], res[("swarm", name)]
        assert r1.returncode in (0, 1), r1.stderr
        assert r2.returncode == r1.returncode, r2.stdout + r2.stderr
        a, b = summary(tmp_path / f"sim-{name}"), summary(tmp_path / f"swarm-{name}")
        assert b["executor"] == "swarm" and a["executor"] == "sim" and b["swarm"]["spawn"] == spawn
        d = summary_diff(a, b)
        assert not d, (name, d[:10])
    return res


@SPAWNS
def test_every_field_equal_with_loss(tmp_path, spawn):
    loss = [*REDUCED, "--set", "network.loss=0.1"]
    res = _both(tmp_path, QUICKSTART, {s: ["--scheme", s, *loss] for s in ("ripple", "parallel", "sequential")},
                spawn=spawn)
    # the wall-clock latency of a swarm's packet: receive (the bus's epoch stamp) minus send (the
    # envelope's), a few milliseconds on one host
    lat = [e["lat_wall_ms"] for e in swarm_helpers.events(tmp_path / "swarm-ripple") if e["ev"] == "recv"]
    assert lat and all(-50.0 < x < 30_000.0 for x in lat), (min(lat), max(lat))
    # swarm up's table names its drops in words (not a raw dict) and gives the wall-clock latency
    out = res[("swarm", "ripple")].stdout
    assert summary(tmp_path / "swarm-ripple")["drops"].get("loss") and "{" not in out
    assert "dropped: lost on the link (random loss)" in out and "wall-clock latency, iterations: p50 / p95" in out


def test_the_table2_baselines_end_equal_on_quickstart(tmp_path):
    """DGS and ASAPP (issue 16) on the full quickstart: every summary field -- states to 1e-9,
    packet and byte counts exactly -- equal in both executors; their own radio types are counted."""
    # a shorter ASAPP clock (0.3 s, 30 windows after its DGS start) keeps CI's time down
    _both(tmp_path, QUICKSTART, {"dgs": ["--scheme", "dgs"],
                                 "asapp": ["--scheme", "asapp", "--set", "estimation.asapp_duration_s=0.3"]},
          timeout_s=600)
    for s, kinds in (("dgs", {"dgs"}), ("asapp", {"dgs", "asapp"})):     # ASAPP starts from DGS
        summ = summary(tmp_path / f"swarm-{s}")
        assert summ["scheme"] == s and summ["packets"]["iteration_total"] > 0
        sent = Counter(e["type"] for e in swarm_helpers.events(tmp_path / f"swarm-{s}")
                       if e["ev"] == "sent" and e["type"] != "init")
        assert set(sent) == kinds and sum(sent.values()) == summ["packets"]["iteration_total"]


def test_a_scheme_added_from_outside_runs_in_both(tmp_path, monkeypatch):
    env = {**swarm_helpers.ENV, "UAVREL_PLUGINS": "once_scheme",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(PLUGINS), os.environ.get("PYTHONPATH")]))}
    monkeypatch.setattr(swarm_helpers, "ENV", env)
    _both(tmp_path, QUICKSTART, {"once": ["--scheme", "once", *REDUCED]})
    s = summary(tmp_path / "swarm-once")
    # every node that iterates did so exactly once, one per phase, in id order
    assert s["scheme"] == "once" and s["rounds"] == 1
    it = [e for e in swarm_helpers.events(tmp_path / "swarm-once") if e["ev"] == "state" and e["kind"] == "iterate"]
    assert [e["uav"] for e in sorted(it, key=lambda e: e["phase"])] == sorted(e["uav"] for e in it)


@pytest.mark.slow
@pytest.mark.parametrize("spawn", ["fork", "exec"])
@pytest.mark.parametrize("model", ["pbm", "nbm"])
def test_every_field_equal_on_paper_10(tmp_path, model, spawn):
    runs = {s: ["--scheme", s, "--model", model] for s in ("ripple", "parallel", "sequential")}
    if model == "pbm":       # the variants beyond the paper (schemes/variants.py), on RIPPLE
        runs.update({f"ripple-{v}": ["--scheme", "ripple", *(x for k, val in fields.items()
                                                             for x in ("--set", f"estimation.{k}={val}"))]
                     for v, fields in VARIANTS.items()})
    _both(tmp_path, SCENARIOS / "paper-10.yaml", runs, timeout_s=900, at_once=1, spawn=spawn)


def test_every_field_equal_with_a_compact_sending_policy(tmp_path):
    """Format F3 features (a subset of the tests, a coarser grid, lzma) decode to what the sender matches with."""
    compact = [*REDUCED, *(x for kv in ("descriptor_bits=128", "keypoint_step_px=0.25", "feature_coder=lzma",
                                        "feature_budget=300") for x in ("--set", f"sensors.common_view.{kv}"))]
    _both(tmp_path, QUICKSTART, {"ripple": ["--scheme", "ripple", *compact]})
    assert summary(tmp_path / "swarm-ripple")["bytes"]["init_total"] > 0
