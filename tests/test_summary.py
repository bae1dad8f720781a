"""summary.per_round: the RMSE after each round, from the run's iterate records."""

from __future__ import annotations

import numpy as np
import pytest

from uavrel.lie import Pose, R_from_ypr
from uavrel.metrics import accuracy
from uavrel.summary import per_round


def _pose(x: float, yaw: float = 0.0) -> Pose:
    return Pose(R_from_ypr(yaw, 0.0, 0.0), np.array([x, 0.0, 0.0]))


def _state(uav: int, phase: int, iteration: int, pose: Pose) -> dict:
    return {"ev": "state", "kind": "iterate", "uav": uav, "phase": phase, "iteration": iteration, **pose.to_dict()}


def test_each_round_is_scored_on_the_states_after_its_last_phase() -> None:
    truth = {1: _pose(0.0), 2: _pose(10.0), 3: _pose(20.0)}
    lti = {1: _pose(0.0), 2: _pose(11.0, 0.1), 3: _pose(22.0, -0.1)}
    moved = {2: _pose(10.5, 0.05), 3: _pose(20.4)}
    events = [
        {"ev": "phase", "phase": 1, "virtual_ms": 5.0},
        {"ev": "phase", "phase": 2, "virtual_ms": 9.0},
        _state(3, 2, 1, moved[3]),                     # records need not come in phase order
        _state(2, 1, 1, moved[2]),
        {"ev": "state", "kind": "lti", "uav": 2, "phase": 0, "iteration": 0, **_pose(99.0).to_dict()},
    ]
    rows = per_round(events, truth, lti)
    assert [r["round"] for r in rows] == [1]            # round 1 reached in phase 1, last reached in phase 2
    assert rows[0]["phase"] == 2 and rows[0]["virtual_time_ms"] == 9.0
    want = accuracy({1: lti[1], **moved}, truth)
    assert rows[0]["rmse_t_m"] == pytest.approx(want.rmse_t_m, abs=1e-12)
    assert rows[0]["rmse_r_deg"] == pytest.approx(want.rmse_r_deg, abs=1e-12)


def test_later_rounds_and_a_clock_override() -> None:
    truth = {1: _pose(0.0), 2: _pose(10.0)}
    lti = {1: _pose(0.0), 2: _pose(12.0)}
    events = [_state(2, 1, 1, _pose(11.0)), _state(2, 3, 2, _pose(10.0))]
    rows = per_round(events, truth, lti, clock={1: 2.0, 3: 7.0})
    assert [(r["round"], r["phase"], r["virtual_time_ms"]) for r in rows] == [(1, 1, 2.0), (2, 3, 7.0)]
    assert rows[0]["rmse_t_m"] == pytest.approx(np.sqrt(1.0 / 2), abs=1e-12)
    assert rows[1]["rmse_t_m"] == pytest.approx(0.0, abs=1e-12)
