from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from uavrel.lie import Pose, rot_z
from uavrel.swarm import tracker_summary


def test_tracker_summary_scores_after_the_best_rigid_alignment(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    truth = {i: Pose(np.eye(3), rng.uniform(-50, 50, 3)) for i in range(1, 7)}
    R = rot_z(0.7) @ np.diag([1.0, 1.0, -1.0])          # rotated and mirrored: ranges cannot tell
    est = {str(i): list(R @ p.t + np.array([5.0, -2.0, 1.0])) for i, p in truth.items()}
    est["6"] = [x + 3.0 for x in est["6"]]               # one node off by 3*sqrt(3) m before alignment
    (tmp_path / "trace").mkdir()
    with open(tmp_path / "trace" / "tracker.jsonl", "w") as f:
        f.write(json.dumps({"ev": "formation", "phase": 4, "positions": est}) + "\n")
    s = tracker_summary(tmp_path, truth)
    assert s["n_uavs"] == 6 and s["steps"] == 1
    assert 0.0 < s["mean_error_m"] < 3.0 * np.sqrt(3.0)
    assert tracker_summary(tmp_path / "nothing", truth) is None
