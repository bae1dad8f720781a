"""The local iterator (schemes/iterator.py) on hand-built neighbourhoods: graph building, one local
solve, the stopping rule, the PBM gauge."""

from __future__ import annotations

import numpy as np

from uavrel.graph.measurements import CommonView, PosePrior, Range
from uavrel.lie import Pose, R_from_ypr, geodesic_deg
from uavrel.scenario import parse_scenario
from uavrel.schemes.iterator import LocalIterator, moved_beyond, objective_settled, realign
from uavrel.schemes.messages import TRUST_FULL, TRUST_NONE, InitCmd, StateRefresh
from uavrel.schemes.nodestate import Estimate, Neighbourhood, NodeConfig
from uavrel.sensors.suite import camera_of

CAM = camera_of(parse_scenario({"n_uavs": 3}))
TRUTH = {1: Pose.identity(), 2: Pose(R_from_ypr(0.4, 0.01, -0.02), np.array([50.0, -20.0, 5.0])),
         3: Pose(R_from_ypr(-0.3, 0.0, 0.01), np.array([90.0, 10.0, 2.0]))}


def _range(a: int, b: int) -> Range:
    return Range(min(a, b), max(a, b), float(np.linalg.norm(TRUTH[a].t - TRUTH[b].t)), 0.1)


def _view(a: int, b: int) -> CommonView:
    """A perfect common-view edge a -> b (a < b)."""
    Ta, Tb = TRUTH[a], TRUTH[b]
    d = float(np.linalg.norm(Tb.t - Ta.t))
    return CommonView(a, b, Ta.R.T @ Tb.R, Ta.R.T @ (Tb.t - Ta.t) / d, d, 0.01, 0.01, 0.1, 100)


def _uav2(cfg: NodeConfig, start: Pose, trust3: int = TRUST_FULL) -> tuple[LocalIterator, Estimate, Neighbourhood]:
    """UAV 2 with perfect ranges and common views to UAV 1 (the root) and UAV 3, both heard."""
    nbhd = Neighbourhood(2, [_range(1, 2), _range(2, 3)], [], None, CAM, lambda *a: None)
    for j, trust in ((1, TRUST_FULL), (3, trust3)):
        msg = InitCmd(j, TRUTH[j], 1 if j == 1 else 2, (_range(j, 2),), (), None, trust)
        if trust == TRUST_NONE:
            nbhd.guesses[j] = msg
        else:
            nbhd.hear(msg)
            nbhd.common_views[j] = _view(min(2, j), max(2, j))
    est = Estimate(start, stopped=False)
    return LocalIterator(2, cfg, nbhd, est), est, nbhd


def test_stopping_rule_fires_on_an_exact_fit_and_on_small_relative_changes() -> None:
    # an exactly fitted local graph: its cost shrinks tenfold per round; relative alone never fires
    costs = [1e-3 * 0.1 ** k for k in range(12)]
    settled = [objective_settled(a, b, 1e-3, 1e-8) for a, b in zip(costs, costs[1:])]
    assert not any(objective_settled(a, b, 1e-3, 0.0) for a, b in zip(costs, costs[1:]))
    assert settled.index(True) == 5          # from 1e-8 to 1e-9: |dF| = 9e-9
    assert objective_settled(35.50, 35.48, 1e-3, 1e-8) and not objective_settled(35.6, 35.5, 1e-3, 1e-8)


def test_realign_undoes_a_rigid_motion_of_the_whole_patch() -> None:
    rng = np.random.default_rng(2)
    broadcast = {j: Pose(R_from_ypr(*rng.normal(size=3) * 0.3), rng.normal(size=3) * 40) for j in (3, 4, 5)}
    mine = Pose(R_from_ypr(0.2, 0.0, 0.1), np.array([10.0, 5.0, 1.0]))
    drift = Pose(R_from_ypr(0.05, 0.02, -0.01), np.array([2.0, -1.0, 0.5]))     # the patch moved as a whole
    solved = {j: drift.compose(p) for j, p in broadcast.items()}
    back = realign(drift.compose(mine), solved, broadcast, (3, 4, 5))
    assert np.allclose(back.t, mine.t, atol=1e-9) and geodesic_deg(back.R, mine.R) < 1e-9


def test_nbm_step_solves_against_the_neighbours_and_stops_by_the_rule() -> None:
    start = Pose(TRUTH[2].R @ R_from_ypr(0.05, 0.0, 0.0), TRUTH[2].t + np.array([3.0, -2.0, 1.0]))
    it, est, _ = _uav2(NodeConfig(model="nbm", min_rounds=2), start)
    it.build()
    assert it.built and it.graph.neighbours == (1, 3) and it.graph.free == (2,)
    assert it.problem is not None and not est.stopped
    msg = it.step()
    assert isinstance(msg, StateRefresh) and msg.src == 2 and msg.iteration == 1 and msg.pose is est.pose
    assert np.linalg.norm(est.pose.t - TRUTH[2].t) < 1e-3 and geodesic_deg(est.pose.R, TRUTH[2].R) < 1e-3
    assert not est.stopped                     # at least min_rounds iterations
    while not est.stopped:
        it.step()
    assert it.iteration < NodeConfig().max_rounds and it.step() is None    # a stopped node does nothing


def test_max_rounds_stops_and_a_node_with_nothing_to_solve_stops_at_build() -> None:
    it, est, _ = _uav2(NodeConfig(model="nbm", max_rounds=1, stop_rel_tol=0.0, stop_abs_tol=0.0), TRUTH[2])
    it.build()
    it.step()
    assert est.stopped and it.iteration == 1
    # a node LTI never placed has nothing to solve, nor has the root (its state is the frame)
    for uav, pose in ((2, None), (1, Pose.identity())):
        est = Estimate(pose, stopped=False)
        lone = LocalIterator(uav, NodeConfig(), Neighbourhood(uav, [], [], None, CAM, lambda *a: None), est)
        lone.build()
        assert lone.built and lone.problem is None and est.stopped and lone.step() is None


def test_pbm_patch_holds_the_members_and_leaves_out_the_guesses() -> None:
    it, _, _ = _uav2(NodeConfig(model="pbm"), TRUTH[2], trust3=TRUST_NONE)
    it.build()
    assert it.graph.neighbours == (1,) and 3 not in it.graph.free     # a guess is never built upon
    it, _, _ = _uav2(NodeConfig(model="pbm"), TRUTH[2])
    it.build()
    assert it.graph.free == (2, 3) and it.graph.fixed == frozenset({1}) and it.graph.prior_ids == (3,)


def test_a_warm_start_at_its_optimum_stops_after_its_first_round_only_with_warm_stop() -> None:
    # carried into the period at the optimum: the first solve changes nothing
    for warm_stop, rounds in ((True, 1), (False, 2)):
        it, est, _ = _uav2(NodeConfig(model="nbm", min_rounds=2, warm_stop=warm_stop), TRUTH[2])
        it.warm = True
        it.build()
        while not est.stopped:
            it.step()
        assert it.iteration == rounds, warm_stop
    # a cold node (period 0) keeps min_rounds even with warm_stop
    it, est, _ = _uav2(NodeConfig(model="nbm", min_rounds=2, warm_stop=True), TRUTH[2])
    it.build()
    it.step()
    assert not est.stopped
    # a warm start far from its optimum does not stop at once: the first solve moves it
    far = Pose(TRUTH[2].R @ R_from_ypr(0.05, 0.0, 0.0), TRUTH[2].t + np.array([3.0, -2.0, 1.0]))
    it, est, _ = _uav2(NodeConfig(model="nbm", min_rounds=2, warm_stop=True), far)
    it.warm = True
    it.build()
    it.step()
    assert not est.stopped


def test_event_triggered_sending_holds_back_a_state_that_moved_less_than_the_threshold() -> None:
    assert moved_beyond(TRUTH[2], TRUTH[2], 0.0, 0.0)          # thresholds 0: the paper sends every iteration
    near = Pose(TRUTH[2].R, TRUTH[2].t + np.array([0.01, 0.0, 0.0]))
    assert not moved_beyond(near, TRUTH[2], 0.05, 0.001) and moved_beyond(near, TRUTH[2], 0.005, 0.001)
    turned = Pose(TRUTH[2].R @ R_from_ypr(0.01, 0.0, 0.0), TRUTH[2].t)
    assert moved_beyond(turned, TRUTH[2], 0.05, 0.005) and not moved_beyond(turned, TRUTH[2], 0.05, 0.02)
    far = Pose(TRUTH[2].R, TRUTH[2].t + np.array([3.0, -2.0, 1.0]))
    cfg = NodeConfig(model="nbm", send_threshold_m=0.05, send_threshold_rad=0.001)
    it, est, _ = _uav2(cfg, far)
    it.build()
    it.sent = far                               # what its neighbours hold (its Init_cmd)
    msg = it.step()                             # moves ~3.7 m: sent
    assert isinstance(msg, StateRefresh) and it.sent is est.pose
    while not est.stopped:
        assert it.step() is None                # at the optimum: nothing moves beyond the threshold
    assert it.skipped >= 1 and it.iteration >= 2


def test_a_carried_prior_pulls_the_own_pose_towards_the_prediction() -> None:
    off = Pose(TRUTH[2].R, TRUTH[2].t + np.array([0.0, 0.0, 2.0]))
    results = {}
    for sigma in (None, 0.05):
        it, est, _ = _uav2(NodeConfig(model="nbm"), TRUTH[2])
        if sigma is not None:
            est.carried = PosePrior(2, off, 0.01, sigma)
        it.build()
        it.step()
        results[sigma] = est.pose.t[2] - TRUTH[2].t[2]
    assert abs(results[None]) < 1e-3 and results[0.05] > 0.05   # the prior drags it up; without, the optimum


def test_a_warm_start_that_moves_less_than_the_sending_threshold_stops_after_one_round() -> None:
    # 1 cm off its (exact) optimum: the objective falls by orders of magnitude, so the objective rule
    # does not settle; the move is under the 5 cm sending threshold, so with warm_stop the round does
    near = Pose(TRUTH[2].R, TRUTH[2].t + np.array([0.01, 0.0, 0.0]))
    for thr, stops in ((0.05, True), (0.0, False)):
        it, est, _ = _uav2(NodeConfig(model="nbm", warm_stop=True, send_threshold_m=thr, send_threshold_rad=thr), near)
        it.warm = True
        it.build()
        it.step()
        assert est.stopped == stops, thr
