"""explain_undetermined: which measurement an undetermined UAV lacks, on hand-made measurement sets."""

from __future__ import annotations

import numpy as np

from uavrel.coverage import explain_undetermined
from uavrel.graph.measurements import CommonView, Detection, MeasurementSet, Range
from uavrel.observability import Observability


def _rng(i: int, j: int) -> Range:
    return Range(min(i, j), max(i, j), 10.0, 0.1)


def _det(i: int, j: int) -> Detection:
    return Detection(i, j, (320.0, 240.0), 1.0)


def _cv(i: int, j: int) -> CommonView:
    return CommonView(i, j, np.eye(3), np.array([1.0, 0.0, 0.0]), 10.0, 0.01, 0.01, 0.1, 50)


def _obs(rot: tuple[int, ...], pos: tuple[int, ...], rot_std: dict, pos_std: dict) -> Observability:
    return Observability(rot, pos, rot_std, pos_std)


# UAVs 1-3 are determined among themselves (common views); 4 has ranges only; 5 detects UAV 2 but
# has no common view; 6 has a common view with 7 only, and 7 with 6 only.
MS = MeasurementSet(
    ranges=[_rng(1, 2), _rng(1, 3), _rng(2, 3), _rng(1, 4), _rng(2, 4), _rng(2, 5), _rng(3, 5), _rng(6, 7)],
    detections=[_det(1, 2), _det(5, 2), _det(2, 5)],
    common_views=[_cv(1, 2), _cv(1, 3), _cv(2, 3), _cv(6, 7)],
)
DETERMINED = [1, 2, 3]


def _by_uav(out: list[dict]) -> dict[int, dict]:
    return {u["uav"]: u for u in out}


def test_a_uav_with_ranges_only_is_told_its_position_lacks_more_than_ranges() -> None:
    obs = _obs((4,), (4,), {4: 90.0}, {4: 120.0})
    (u,) = explain_undetermined(MS, [1, 2, 3, 4], DETERMINED, obs)
    assert u["uav"] == 4 and u["not_pinned"] == ["rotation", "position"]
    assert (u["n_ranges"], u["n_detections"], u["n_common_views"]) == (2, 0, 0)
    assert u["pos_std_m"] == 120.0 and u["rot_std_deg"] == 90.0
    r = u["reason"]
    assert r.startswith("UAV 4: rotation and position not pinned (90°, 120 m): ")
    assert "no common view, detects no determined UAV" in r
    assert "ranges to determined 1, 2 only" in r
    assert r.endswith("2 ranges, 0 detections, 0 common views")


def test_position_alone_not_pinned_names_the_ranges() -> None:
    obs = _obs((), (4,), {4: 1.0}, {4: 120.0})
    (u,) = explain_undetermined(MS, [1, 2, 3, 4], DETERMINED, obs)
    assert u["reason"].startswith("UAV 4: position not pinned (std 120 m): ranges to determined 1, 2 only;")


def test_a_uav_with_a_detection_but_no_common_view_is_told_its_rotation_lacks_one() -> None:
    obs = _obs((5,), (), {5: 87.0}, {5: 1.0})
    (u,) = explain_undetermined(MS, [1, 2, 3, 5], DETERMINED, obs)
    assert u["not_pinned"] == ["rotation"]
    assert u["reason"] == ("UAV 5: rotation not pinned (std 87°): no common view, detects only determined 2; "
                           "2 ranges, 2 detections, 0 common views")


def test_a_common_view_with_an_undetermined_uav_only_and_a_free_direction() -> None:
    # 6 and 7 see each other's scene, but nothing ties the pair to the determined UAVs; 7's
    # position std is within the limit because it lies in a null direction (std leaves it out)
    obs = _obs((6, 7), (6, 7), {6: 48.0, 7: 48.0}, {6: 200.0, 7: 3.0})
    out = _by_uav(explain_undetermined(MS, range(1, 8), DETERMINED + [4, 5], obs))
    assert set(out) == {6, 7}
    assert out[6]["reason"].startswith("UAV 6: rotation and position not pinned (48°, 200 m): "
                                       "no measurement with a determined UAV (only with 7);")
    assert "(rotation 48°, position free)" in out[7]["reason"]
    obs = _obs((6,), (), {6: 48.0}, {6: 1.0})
    (u,) = explain_undetermined(MS, [1, 2, 3, 6], DETERMINED, obs)
    assert "common view only with undetermined 7" in u["reason"]


def test_unestimated_and_guessed_uavs_and_the_lti_method() -> None:
    obs = _obs((), (), {4: 1.0, 5: 1.0}, {4: 1.0, 5: 1.0})
    out = _by_uav(explain_undetermined(MS, [1, 2, 3, 4, 5], DETERMINED, obs, estimated={1, 2, 3, 5},
                                       guesses={5}, init_methods={5: "range-guess-yaw-guess"}))
    assert out[4]["reason"].startswith("UAV 4: no estimate")
    assert "LTI could only guess it (range-guess-yaw-guess)" in out[5]["reason"]
    assert out[5]["init_method"] == "range-guess-yaw-guess" and out[5]["not_pinned"] == []


def test_every_determined_uav_gives_an_empty_list() -> None:
    assert explain_undetermined(MS, [1, 2, 3], DETERMINED, _obs((), (), {}, {})) == []


def test_the_printed_lines_are_capped_and_the_rest_counted() -> None:
    from uavrel.report import coverage_notes
    und = [{"uav": i, "reason": f"UAV {i}: rotation not pinned (std 90°): no common view"} for i in range(2, 15)]
    s = {"n_uavs": 20, "n_determined": 7, "rmse_all": {"n": 20}, "undetermined": und}
    lines = coverage_notes(s, cap=10)
    assert lines[0].startswith("warning: 13 of 20 UAVs are not determined")
    assert [ln.strip() for ln in lines[1:11]] == [u["reason"] for u in und[:10]]
    assert lines[11].strip().startswith("... and 3 more")
    assert coverage_notes({**s, "n_determined": 20}) == []


def test_a_uav_with_the_pinning_edges_and_still_undetermined_is_weakly_held() -> None:
    ms = MeasurementSet(ranges=[_rng(2, 8)], detections=[_det(2, 8)])
    (u,) = explain_undetermined(ms, [1, 2, 8], DETERMINED, _obs((), (8,), {8: 1.0}, {8: 70.0}))
    assert u["reason"] == ("UAV 8: position not pinned (std 70 m): weakly held: detected by 2, ranges to 2; "
                           "1 range, 1 detection, 0 common views")
