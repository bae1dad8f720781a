"""``uavrel sim SCENARIO --save-images``: the pictures behind the common-view edges.

Writes into ``RUN_DIR/report/``:

* ``view_<i>.png`` — UAV i's rendered camera image (as its ORB saw it: exposure, noise)
  with its ORB keypoints drawn as small circles;
* ``matches_<i>_<j>.png`` — per common-view edge (i < j) of period 0, the two images side
  by side with the inlier matches in green and the rejected matches in faint red (like the
  2023 paper's Fig. 3).

The images are re-rendered from the true poses: rendering and extraction are
deterministic per (scenario, seed, UAV, period), so they are exactly the images whose
features produced the run's edges, and the verification is re-run with the same call as
:func:`uavrel.sensors.commonview.common_view_edge` to recover the match list and inlier
mask. Synthetic-landmark scenarios have no images: :func:`save_images` returns a note
and writes nothing.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import cv2

from uavrel.scenario import Scenario
from uavrel.sensors.suite import SensorSuite

log = logging.getLogger(__name__)


@dataclass
class SavedImages:
    """What :func:`save_images` wrote (paths), or why it wrote nothing (``note``)."""

    folder: Path | None = None
    views: list[Path] = field(default_factory=list)
    matches: list[Path] = field(default_factory=list)
    note: str = ""


def save_images(scenario: Scenario, run_dir: Path, suite: SensorSuite | None = None, period: int = 0) -> SavedImages:
    """Write every UAV's view and every common-view edge's match picture into ``run_dir/report``.

    ``suite`` (optional) reuses the run's sensors so the scene is not built twice."""
    if scenario.sensors.common_view.front_end != "rendered":
        return SavedImages(note=f"--save-images: scenario {scenario.name!r} uses the "
                                f"{scenario.sensors.common_view.front_end} front end; there are no images to save")
    if not scenario.sensors.common_view.enabled:
        return SavedImages(note="--save-images: common view is disabled in this scenario; no images to save")
    from uavrel.vision.draw import draw_features, draw_matches  # heavy; only when asked for
    from uavrel.vision.verify import VerifyDebug, estimate_relative_pose

    suite = suite or SensorSuite(scenario)
    fe = suite.front_end
    poses = suite.world.poses(period)
    out = Path(run_dir) / "report"
    out.mkdir(parents=True, exist_ok=True)
    res = SavedImages(folder=out)
    images, feats = {}, {}
    for i in sorted(poses):
        images[i] = fe.render(i, poses[i], period)
        feats[i] = fe.extractor.extract(images[i])
        p = out / f"view_{i}.png"
        cv2.imwrite(str(p), draw_features(images[i], feats[i]))
        res.views.append(p)
    ms, _ = suite.all_measurements(period)
    min_matches = scenario.sensors.common_view.min_matches
    for e in sorted(ms.common_views, key=lambda e: (e.i, e.j)):
        dbg = VerifyDebug()
        estimate_relative_pose(feats[e.i], feats[e.j], suite.camera.K, min_inliers=min_matches, debug=dbg)
        pic = draw_matches(images[e.i], images[e.j], feats[e.i], feats[e.j], dbg.pairs, dbg.inlier_mask)
        label = f"UAV {e.i} - UAV {e.j}: {int(dbg.inlier_mask.sum())} inliers of {len(dbg.pairs)} matches"
        cv2.putText(pic, label, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(pic, label, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 1, cv2.LINE_AA)
        p = out / f"matches_{e.i}_{e.j}.png"
        cv2.imwrite(str(p), pic)
        res.matches.append(p)
    res.note = (f"--save-images: {len(res.views)} views and {len(res.matches)} common-view match pictures "
                f"in {out}")
    log.info(res.note)
    return res
