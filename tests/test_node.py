"""Who takes part in the iterations (schemes/node.py, ``estimation.members``).

quickstart seed 1 has both kinds of unsure UAV after LTI: two placed by position only (seen by a
trusted UAV, yaw ambiguous: trust POSITION) and four last-resort guesses (trust NONE).
"""

from __future__ import annotations

import numpy as np
import pytest
from swarm_helpers import QUICKSTART

from uavrel.scenario import load_scenario
from uavrel.schemes.messages import TRUST_NONE, TRUST_POSITION
from uavrel.schemes.assembly import stop_reason
from uavrel.sim import InProcessExecutor


def _after_lti(members: str) -> InProcessExecutor:
    s = load_scenario(QUICKSTART, ["seed=1", f"estimation.members={members}"])
    ex = InProcessExecutor(s)
    ex.run_lti()              # its last phase (lti_graph) builds every local graph
    return ex


@pytest.fixture(scope="module")
def runs() -> dict[str, InProcessExecutor]:
    return {m: _after_lti(m) for m in ("position", "full")}


def _in_graphs(ex: InProcessExecutor, j: int) -> bool:
    return any(n.graph is not None and j in n.graph.neighbours for i, n in ex.nodes.items() if i != j)


def test_position_trusted_uavs_iterate_and_enter_their_neighbours_graphs(runs):
    on, off = runs["position"], runs["full"]
    pos = [i for i, n in on.nodes.items() if n.trust == TRUST_POSITION]
    assert pos, "the scenario needs position-trusted UAVs"
    for i in pos:
        n = on.nodes[i]
        assert n.member and not n.stopped
        assert _in_graphs(on, i), i
        assert i in on.planner.running()
    for i in pos:            # members=full: they keep LTI's placement, nobody builds on them
        n = off.nodes[i]
        if n.trust == TRUST_POSITION:            # (unless resolved late, then FULL and late)
            assert not n.member and n.stopped and stop_reason(n, 60) == "lti_yaw_ambiguous"
        assert not _in_graphs(off, i), i


def test_guesses_never_iterate_nor_enter_graphs(runs):
    for ex in runs.values():
        guesses = [i for i, n in ex.nodes.items() if n.trust == TRUST_NONE]
        assert guesses
        for i in guesses:
            assert ex.nodes[i].stopped and not _in_graphs(ex, i), i
            assert stop_reason(ex.nodes[i], 60) == "lti_guess"


def test_lti_refine_off_keeps_the_papers_placement():
    """estimation.lti_refine=false skips the polish of each placement: same UAVs placed, same
    single Init_cmd each, different (unpolished) poses."""
    from uavrel.metrics import accuracy
    out = {}
    for refine in ("true", "false"):
        ex = InProcessExecutor(load_scenario(QUICKSTART, [f"estimation.lti_refine={refine}"]))
        ex.run_lti()
        sent = [e for e in ex.record.events if e["ev"] == "sent" and e["type"] == "init"]
        assert sorted(e["uav"] for e in sent) == sorted(ex.record.lti_states)
        out[refine] = ex
    a, b = out["true"].record.lti_states, out["false"].record.lti_states
    assert set(a) == set(b)
    assert any(not np.allclose(a[i].t, b[i].t) for i in a)
    truth = out["true"].suite.world.poses_uav1(0)
    ids = sorted(a)
    assert accuracy(a, truth, ids).rmse_t_m < accuracy(b, truth, ids).rmse_t_m    # the polish helps


def test_lti_ends_with_one_graph_phase_that_builds_every_local_graph(runs):
    """The build belongs to initialisation (schedule.py): charged there, every scheme pays it
    alike; built at a node's first iteration, it was charged to parallel alone."""
    ex = runs["position"]
    kinds = [p["kind"] for p in ex.planner.phases]
    assert kinds.count("lti_graph") == 1 and kinds[-1] == "lti_graph"
    graph_phase = ex.planner.phases[-1]
    assert graph_phase["active"] == len(ex.nodes) and graph_phase["air_ms"] == 0.0
    assert graph_phase["compute_ms"] > 0.0
    assert ex.planner.lti_virtual_ms == graph_phase["virtual_ms"]
    assert all(n.graph is not None or n.stopped for n in ex.nodes.values())
    members = [n for n in ex.nodes.values() if n.member and not n.is_root]
    assert members and all(n.graph is not None and n.local.problem is not None for n in members)
