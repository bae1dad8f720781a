"""The node (schemes/node.py): how it routes the planner's phases to LTI placement and the local
iterator, on hand-built nodes; and who takes part in the iterations (``estimation.members``) on
quickstart seed 1, which has both kinds of unsure UAV after LTI: two placed by position only
(seen by a trusted UAV, yaw ambiguous: trust POSITION) and four last-resort guesses (trust NONE).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uavrel.graph.measurements import CommonView, Range
from uavrel.lie import Pose, R_from_ypr
from uavrel.scenario import load_scenario, parse_scenario
from uavrel.schemes.assembly import stop_reason
from uavrel.schemes.messages import TRUST_NONE, TRUST_POSITION, InitCmd, StateRefresh
from uavrel.schemes.node import Node
from uavrel.schemes.nodestate import NodeConfig
from uavrel.schemes.schedule import Phase
from uavrel.sensors.suite import camera_of
from uavrel.sim import InProcessExecutor

QUICKSTART = Path(__file__).resolve().parents[2] / "scenarios" / "quickstart.yaml"


CAM = camera_of(parse_scenario({"n_uavs": 2}))
T2 = Pose(R_from_ypr(0.4, 0.01, -0.02), np.array([50.0, -20.0, 5.0]))
R12 = Range(1, 2, float(np.linalg.norm(T2.t)), 0.1)


def _pair(cfg: NodeConfig) -> tuple[Node, Node]:
    """UAV 1 (the root) and UAV 2, with a perfect common view between them."""
    e = CommonView(1, 2, T2.R, T2.t / R12.d_m, R12.d_m, 0.01, 0.01, 0.1, 100)
    cv = lambda i, fi, j, fj, d: e  # noqa: E731
    return Node(1, [R12], [], None, CAM, cfg, cv), Node(2, [R12], [], None, CAM, cfg, cv)


def test_the_root_announces_once_and_never_iterates() -> None:
    root, _ = _pair(NodeConfig())
    msg = root.begin_phase(Phase(1, "lti", (1,), {1: 0}))
    assert isinstance(msg, InitCmd) and msg.src == 1 and msg.layer == 1
    r = root.end_phase(Phase(1, "lti", (1,), {1: 0}), [])
    assert (r.initialised, r.pending_init, r.stopped, r.layer, r.iteration) == (True, False, True, 1, 0)
    assert root.begin_phase(Phase(2, "lti", (1,), {1: 0})) is None
    root.begin_phase(Phase(3, "lti_graph", (1, 2)))
    assert root.graph is not None and root.begin_phase(Phase(4, "iterate", (1,), {1: 0})) is None


def test_phases_route_to_placement_then_to_the_local_iterator() -> None:
    root, n2 = _pair(NodeConfig(model="nbm"))
    init1 = root.begin_phase(Phase(1, "lti", (1,), {1: 0}))
    r = n2.end_phase(Phase(1, "lti", (1,), {1: 0}), [init1])
    assert r.initialised and r.pending_init and r.layer == 2 and n2.init_method == "common_view"
    msg = n2.begin_phase(Phase(2, "lti", (2,), {2: 0}))
    n2.note_sent(321)
    r = n2.end_phase(Phase(2, "lti", (2,), {2: 0}), [])
    assert isinstance(msg, InitCmd) and r.sent_bytes == 321 and not r.pending_init and n2.init_pose is msg.pose
    assert n2.graph is None
    n2.begin_phase(Phase(3, "lti_graph", (1, 2)))          # closes LTI for every node, active or not
    graph = n2.graph
    n2.close_lti()
    assert graph is not None and n2.graph is graph and graph.neighbours == (1,)
    assert n2.begin_phase(Phase(4, "iterate", (3,), {3: 0})) is None       # not active
    step = n2.begin_phase(Phase(5, "iterate", (2,), {2: 0}))
    assert isinstance(step, StateRefresh) and step.iteration == n2.iteration == 1 and n2.cost is not None
    moved = Pose(np.eye(3), np.array([1.0, 0.0, 0.0]))
    n2.end_phase(Phase(6, "iterate", (1,), {1: 0}), [StateRefresh(1, 1, moved)])
    assert n2.neighbourhood.states[1] is moved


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
