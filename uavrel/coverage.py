"""Why a UAV is not determined: which measurement it lacks, one line per UAV.

:func:`explain_undetermined` reads the measurement set, the observability result
(:mod:`uavrel.observability`) and LTI's placement of each node, and names for every UAV
outside the determined set what is not pinned and what would pin it:

* a **rotation** is pinned by a common view with a determined UAV, or by its own detections
  of two determined UAVs (a detection fixes the bearing in the detecting camera; ranges say
  nothing about rotations);
* a **position** is pinned by a common view with a determined UAV, by a detection of it by a
  determined UAV (or its own detection of one, once its rotation is pinned) with a range, or by
  ranges to three determined UAVs.

"Determined" is the summary's set (within the observability limits and estimated). The
reasons are read off the direct edges; a UAV that has such an edge and is still undetermined
is reported as weakly held (the determined UAVs it hangs on are themselves near the limits, or
the edges' geometry leaves a direction soft).
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping

from uavrel.graph.measurements import MeasurementSet
from uavrel.observability import MAX_POS_STD_M, MAX_ROT_STD_DEG, Observability

#: Ranges to this many determined UAVs pin a position without any other edge.
RANGES_FOR_POSITION = 3
#: Own detections of this many determined UAVs pin a rotation without a common view.
DETECTIONS_FOR_ROTATION = 2


def _ids(xs: Iterable[int]) -> str:
    xs = sorted(xs)
    return ", ".join(str(x) for x in xs)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _partners(ms: MeasurementSet, i: int) -> dict[str, set[int]]:
    ranges = {m.j if m.i == i else m.i for m in ms.ranges if i in (m.i, m.j)}
    sees = {m.j for m in ms.detections if m.i == i}
    seen_by = {m.i for m in ms.detections if m.j == i}
    cv = {m.j if m.i == i else m.i for m in ms.common_views if i in (m.i, m.j)}
    return {"ranges": ranges, "sees": sees, "seen_by": seen_by, "common_view": cv}


def _rotation_cause(p: dict[str, set[int]], det: set[int]) -> str:
    cv_det = p["common_view"] & det
    sees_det = p["sees"] & det
    if cv_det or len(sees_det) >= DETECTIONS_FOR_ROTATION:
        held = ([f"common view with {_ids(cv_det)}"] if cv_det else []) + \
               ([f"detects {_ids(sees_det)}"] if sees_det else [])
        return "weakly held: " + ", ".join(held)
    cv = ("no common view" if not p["common_view"] else
          f"common view only with undetermined {_ids(p['common_view'])}")
    sees = "detects no determined UAV" if not sees_det else f"detects only determined {_ids(sees_det)}"
    return f"{cv}, {sees}"


def _position_cause(p: dict[str, set[int]], det: set[int], rotation_pinned: bool) -> str:
    cv_det = p["common_view"] & det
    seen_det = p["seen_by"] & det
    sees_det = p["sees"] & det if rotation_pinned else set()
    rng_det = p["ranges"] & det
    if cv_det or ((seen_det or sees_det) and rng_det) or len(rng_det) >= RANGES_FOR_POSITION:
        held = ([f"common view with {_ids(cv_det)}"] if cv_det else []) + \
               ([f"detected by {_ids(seen_det)}"] if seen_det else []) + \
               ([f"detects {_ids(sees_det)}"] if sees_det else []) + \
               ([f"ranges to {_ids(rng_det)}"] if rng_det else [])
        return "weakly held: " + ", ".join(held)
    if seen_det or sees_det:
        # a detection gives a direction; without a range the distance along it stays free
        return f"{'detected by' if seen_det else 'detects'} {_ids(seen_det or sees_det)} but no range to a determined UAV"
    if rng_det:
        return f"ranges to determined {_ids(rng_det)} only"
    return "no range, detection or common view with a determined UAV"


def _std(x: float | None, limit: float, unit: str) -> str:
    """The marginal std, or "free" for a node in a null direction (its std excludes that direction)."""
    return f"{x:.0f}{unit}" if x is not None and x > limit else "free"


def explain_undetermined(ms: MeasurementSet, ids: Iterable[int], determined: Collection[int],
                         obs: Observability, *, init_methods: Mapping[int, str] | None = None,
                         estimated: Collection[int] | None = None,
                         guesses: Collection[int] = ()) -> list[dict]:
    """One record per UAV of ``ids`` outside ``determined``, in id order:
    ``{uav, reason, pos_std_m, rot_std_deg, n_ranges, n_detections, n_common_views, not_pinned,
    init_method}``. ``reason`` is one line such as ``"UAV 9: position not pinned (std 120 m): ranges
    to determined 3, 7 only; 2 ranges, 0 detections, 0 common views"``. ``n_detections`` counts
    the detections by and of the UAV; ``not_pinned`` lists "rotation" and/or "position"; the stds
    are the marginal ones (None where the node was not analysed). The reason says "free" instead
    of a std where the node lies in a null direction of the information matrix and its std, which
    leaves that direction out, is within the limit."""
    det = set(determined)
    rot_bad, pos_bad = set(obs.rotation_undetermined), set(obs.position_undetermined)
    rot_std, pos_std = obs.rot_std_deg or {}, obs.pos_std_m or {}
    methods = init_methods or {}
    out = []
    for i in sorted(ids):
        if i in det:
            continue
        p = _partners(ms, i)
        n_det = len(p["sees"]) + len(p["seen_by"])
        counts = (f"{_plural(len(p['ranges']), 'range')}, {_plural(n_det, 'detection')}, "
                  f"{_plural(len(p['common_view']), 'common view')}")
        method = methods.get(i)
        not_pinned = [k for k, bad in (("rotation", i in rot_bad), ("position", i in pos_bad)) if bad]
        if estimated is not None and i not in estimated:
            head = "no estimate"
        elif not_pinned:
            stds = ([_std(rot_std.get(i), MAX_ROT_STD_DEG, "°")] if "rotation" in not_pinned else []) + \
                   ([_std(pos_std.get(i), MAX_POS_STD_M, " m")] if "position" in not_pinned else [])
            linked = set().union(*p.values())
            if len(not_pinned) == 2 and not linked & det:
                causes = ["no measurement with a determined UAV" +
                          (f" (only with {_ids(linked)})" if linked else "")]
            else:
                causes = ([_rotation_cause(p, det)] if "rotation" in not_pinned else []) + \
                         ([_position_cause(p, det, "rotation" not in not_pinned)] if "position" in not_pinned else [])
            if len(stds) == 1:
                std_text = "a free direction" if stds[0] == "free" else f"std {stds[0]}"
            elif stds == ["free", "free"]:
                std_text = "free directions"
            elif "free" in stds:
                std_text = f"rotation {stds[0]}, position {stds[1]}"
            else:
                std_text = ", ".join(stds)
            head = f"{' and '.join(not_pinned)} not pinned ({std_text}): {'; '.join(causes)}"
        elif i in guesses:
            head = f"the measurements pin it, but LTI could only guess it ({method or 'no method'}), so no scheme estimates it"
        else:
            head = "not counted as determined"
        reason = f"UAV {i}: {head}; {counts}"
        out.append({"uav": i, "reason": reason, "pos_std_m": pos_std.get(i), "rot_std_deg": rot_std.get(i),
                    "n_ranges": len(p["ranges"]), "n_detections": n_det,
                    "n_common_views": len(p["common_view"]), "not_pinned": not_pinned,
                    "init_method": method})
    return out
