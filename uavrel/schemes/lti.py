"""Locating Then Informing (section IV-B): how one node places itself from its neighbours.

The order follows DESIGN.md ("LTI order matters"): a common-view edge to an initialised
neighbour fixes the whole pose (eq. 10, corrected: R_j = R_i R_ij, t_j = t_i + d R_i t_ij);
otherwise a detection in either direction plus the range fixes the position up to the
node's yaw, and the yaw comes from a 1-D search over every constraint to initialised
neighbours (ranges and detections both ways), with roll and pitch level in UAV 1's frame.
The paper's rule applies: a node initialises only with a range and at least one visual
link to an initialised neighbour; otherwise it waits (delayed initialisation).
Trilateration from four or more ranges is a last resort used only when LTI has ended.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from uavrel.camera import Camera
from uavrel.graph.measurements import CommonView, Detection, Range
from uavrel.lie import Pose, rot_z, ypr_from_R
from uavrel.workmeter import charge

_YAW_GRID = np.radians(np.arange(0.0, 360.0, 2.0))
#: Yaws within this whitened cost of the best are plausible (chi-square, 3 sigma in 1-D).
_AMBIGUITY_CHI2 = 9.0
#: The yaw counts as determined when every plausible yaw lies within this of the best.
_MAX_YAW_SPREAD_DEG = 20.0
#: Grid local minima refined (the deepest first); more basins than this means noise ripples.
_MAX_BASINS = 8


@dataclass(frozen=True)
class InitContext:
    """What a node knows when it tries to initialise."""

    me: int
    poses: dict[int, Pose]                  # initialised neighbours heard from
    ranges: dict[int, Range]                # my ranges, by the other end
    my_detections: dict[int, Detection]     # what I detected, by target
    their_detections: dict[int, Detection]  # who detected me, by detector
    common_views: dict[int, CommonView]     # verified edges with neighbours, by the other end
    camera: Camera
    rot_ok: frozenset[int] | None = None    # anchors whose rotation may be used (None: all)
    detection_range_m: float = 0.0          # 0: no negative evidence
    miss_penalty: float = 6.0               # -2 log(miss rate): an undetected UAV in view


@dataclass(frozen=True)
class InitResult:
    pose: Pose
    method: str      # "common_view" | "seen_by" | "sees" | "trilateration"
    helper: int      # the neighbour the position came from (or -1)
    yaw_determined: bool


def _from_common_view(ctx: InitContext, j: int, e: CommonView) -> Pose:
    return _across(ctx.me, ctx.poses[j], e)


def _across(me: int, Tj: Pose, e: CommonView) -> Pose:
    """Pose of ``me`` from the other end's pose ``Tj`` and their common-view edge (eq. 10, corrected)."""
    if e.i == me:            # e: R_me^T R_j, t_j - t_me = d R_me t_dir
        R = Tj.R @ e.R_ij.T
        return Pose(R, Tj.t - e.d_m * (R @ e.t_dir_ij))
    R = Tj.R @ e.R_ij        # e.i == j: R_j^T R_me, t_me - t_j = d R_j t_dir
    return Pose(R, Tj.t + e.d_m * (Tj.R @ e.t_dir_ij))


def _camera_ray_point(camera: Camera, T: Pose, u_px: tuple[float, float], d_m: float) -> np.ndarray:
    """World point on the camera ray of pixel u whose distance from the body centre is d."""
    ray_c = np.array([(u_px[0] - camera.cx) / camera.fx, (u_px[1] - camera.cy) / camera.fy, 1.0])
    a = camera.T_bc.R @ (ray_c / np.linalg.norm(ray_c))
    k = camera.T_bc.t
    ak = float(a @ k)
    s = -ak + np.sqrt(max(ak * ak - float(k @ k) + d_m * d_m, 0.0))
    return T.R @ (s * a + k) + T.t


def _cost(ctx: InitContext, R: np.ndarray, t: np.ndarray) -> float:
    """Whitened squared error of every constraint to initialised neighbours."""
    charge("lti_cost")
    charge("lti_term", len(ctx.ranges) + len(ctx.my_detections) + len(ctx.their_detections) + len(ctx.common_views)
           + (2 * len(ctx.poses) if ctx.detection_range_m > 0 else 0))
    c = 0.0
    me = Pose(R, t)
    for k, r in ctx.ranges.items():
        if k in ctx.poses:
            c += ((np.linalg.norm(t - ctx.poses[k].t) - r.d_m) / r.sigma_m) ** 2
    for k, det in ctx.my_detections.items():
        if k in ctx.poses:
            c += _reproj(ctx.camera, me, ctx.poses[k].t, det)
    for k, det in ctx.their_detections.items():
        if _rot_usable(ctx, k):
            c += _reproj(ctx.camera, ctx.poses[k], t, det)
    for k, e in ctx.common_views.items():
        if k in ctx.poses and not _rot_usable(ctx, k):
            c += _direction_chi2(e, ctx.me, R, t, ctx.poses[k].t)
    if ctx.detection_range_m > 0:
        # Negative evidence: an initialised UAV that would be in my image but that I did not
        # detect (or that would see me but did not) makes this placement unlikely.
        for k, Tk in ctx.poses.items():
            if k not in ctx.my_detections and _would_see(ctx, me, Tk.t):
                c += ctx.miss_penalty
            if k not in ctx.their_detections and _rot_usable(ctx, k) and _would_see(ctx, Tk, t):
                c += ctx.miss_penalty
    return c


#: Angular floor (rad) of a common-view direction to an anchor known by position only: its LTI
#: position carries about a metre of error at 50-100 m.
_DIRECTION_FLOOR_RAD = np.radians(1.0)


def _direction_chi2(e: CommonView, me: int, R: np.ndarray, t: np.ndarray, t_k: np.ndarray) -> float:
    """Whitened squared angle between a common view's direction to k and the placed one.

    A neighbour whose yaw LTI could not pin down still has a trusted position (seen by a trusted
    UAV), and the edge gives the direction to it in my body frame (directly if I am its i end,
    through R_ij if I am its j end), so it pins my yaw although its own rotation is unknown.
    """
    if e.i == me:
        u, sig = e.t_dir_ij, e.sigma_dir_rad
    else:                    # t_me - t_k = d R_k t_dir and R_k = R_me R_ij^T
        u, sig = -(e.R_ij.T @ e.t_dir_ij), float(np.hypot(e.sigma_dir_rad, e.sigma_rot_rad))
    d = R.T @ (t_k - t)
    n = float(np.linalg.norm(d))
    if n < 1e-6:
        return 1e6
    ang = float(np.arccos(np.clip(float(u @ d) / n / float(np.linalg.norm(u)), -1.0, 1.0)))
    return (ang / float(np.hypot(sig, _DIRECTION_FLOOR_RAD))) ** 2


def _rot_usable(ctx: InitContext, k: int) -> bool:
    """Whether anchor k's rotation may be used (its own yaw was pinned down)."""
    return k in ctx.poses and (ctx.rot_ok is None or k in ctx.rot_ok)


def _would_see(ctx: InitContext, T_obs: Pose, p: np.ndarray) -> bool:
    p_c = ctx.camera.world_to_camera(T_obs, p)
    if p_c[2] < 1.0 or np.linalg.norm(p_c) > ctx.detection_range_m:
        return False
    return bool(ctx.camera.in_image(ctx.camera.project(p_c), 20.0)[0])


def _reproj(camera: Camera, T_obs: Pose, p: np.ndarray, det: Detection) -> float:
    p_c = camera.world_to_camera(T_obs, p)
    if p_c[2] < 0.5:
        return 1e6
    uv = camera.project(p_c)[0]
    return float(np.sum(((uv - np.asarray(det.u_px)) / det.sigma_px) ** 2))


def _best_yaw(ctx: InitContext, position_of_yaw) -> tuple[Pose, bool]:
    """Yaw by a 1-D search (:func:`_best_angle`), the position following from it."""
    def pose_of(yaw: float) -> tuple[np.ndarray, np.ndarray]:
        R = rot_z(yaw)
        return R, position_of_yaw(R)

    _, pose, ok = _best_angle(ctx, pose_of)
    return pose, ok


def rotate_about(pose: Pose, pivot: np.ndarray, psi: float) -> Pose:
    """``pose`` turned by ``psi`` about the vertical through ``pivot`` (UAV 1's frame)."""
    Rz = rot_z(psi)
    return Pose(Rz @ pose.R, pivot + Rz @ (pose.t - pivot))


def resolve_frame(ctx: InitContext, nominal: Pose, pivot: np.ndarray) -> tuple[float, Pose, bool]:
    """The rotation of a LTI frame (:mod:`uavrel.schemes.frames`) that best
    fits this node's constraints to placed neighbours, its pose so turned, and whether the
    constraints pin the rotation down: the 1-D search of :func:`_best_angle` over the frame's one
    unknown instead of the node's own yaw."""
    def pose_of(psi: float) -> tuple[np.ndarray, np.ndarray]:
        p = rotate_about(nominal, pivot, psi)
        return p.R, p.t

    return _best_angle(ctx, pose_of)


#: Position sigma (m) of a member implied across a common-view edge against its own frame's
#: placement: the edge's direction error at 50-100 m plus the frames' LTI chains.
_FRAME_PAIR_SIGMA_M = 3.0
#: Worst whitened misfit at which two frames' placements are taken as consistent.
_FRAME_PAIR_MAX_CHI2 = 27.0


def fix_two_frames(me: int, mine: Pose, my_pivot: np.ndarray, other: int, theirs: Pose, their_pivot: np.ndarray,
                   e: CommonView) -> tuple[float, float, bool]:
    """The rotations of two LTI frames that a common-view edge between a member of each makes
    consistent, and whether the edge pins them down.

    Frames turn about different pivots, so for my frame's rotation psi the edge implies the
    other member's pose, whose yaw gives the other frame's rotation and whose position must
    then be where that rotation puts the member: the misfit is a function of psi alone, searched
    as LTI searches a yaw."""
    def implied(psi: float) -> tuple[Pose, float]:
        P = _across(other, rotate_about(mine, my_pivot, psi), e)
        return P, float(ypr_from_R(P.R @ theirs.R.T)[0])

    def misfit(psi: float) -> float:
        charge("lti_cost")          # priced as one placement-cost evaluation
        P, psi_o = implied(psi)
        pred = rotate_about(theirs, their_pivot, psi_o)
        return float(np.sum((P.t - pred.t) ** 2)) / _FRAME_PAIR_SIGMA_M ** 2

    psi, c, ok = _search_angle(misfit)
    return psi, implied(psi)[1], ok and c <= _FRAME_PAIR_MAX_CHI2


def _best_angle(ctx: InitContext, pose_of) -> tuple[float, Pose, bool]:
    """An angle (a yaw, or a frame's rotation: ``pose_of(angle) -> (R, t)``) by a 1-D search; also
    whether the constraints pin it down (one clear minimum).

    The cost is sharp: a UWB sigma of 0.1 m at a 100 m lever makes a 2-degree grid step worth
    ~1000 in chi-square, so grid values say little about how deep each basin is, and the fine
    search of the grid's best alone can settle in the wrong basin (docs/ARCHITECTURE.md, "LTI yaw
    search"). So every grid local minimum is refined on its own, and the ambiguity test compares
    the refined basin minima.
    """
    angle, _, ok = _search_angle(lambda a: _cost(ctx, *pose_of(a)))
    return angle, Pose(*pose_of(angle)), ok


def _search_angle(cost_fn) -> tuple[float, float, bool]:
    """(angle, cost, determined) of a 1-D search over a full turn (see :func:`_best_angle`)."""
    def cost(yaw: float) -> float:
        c = cost_fn(yaw)
        return c if np.isfinite(c) else 1e300

    costs = np.array([cost(y) for y in _YAW_GRID])
    n = len(costs)
    basins = [k for k in range(n) if costs[k] <= costs[k - 1] and costs[k] <= costs[(k + 1) % n]]
    basins = sorted(basins, key=lambda k: costs[k])[:_MAX_BASINS]
    step = _YAW_GRID[1] - _YAW_GRID[0]
    refined = [_refine_yaw(cost, _YAW_GRID[k], costs[k], step) for k in basins]
    c_best, y_best = min(refined)
    # plausible: refined basin bottoms and grid yaws (upper bounds of their basins) near the
    # best -- the grid term keeps a flat cost (negative evidence only) ambiguous
    plausible = [y for c, y in refined if c <= c_best + _AMBIGUITY_CHI2]
    plausible += list(_YAW_GRID[costs <= c_best + _AMBIGUITY_CHI2])
    spread = np.abs(np.angle(np.exp(1j * (np.array(plausible) - y_best))))
    determined = bool(np.max(spread) <= np.radians(_MAX_YAW_SPREAD_DEG))
    return float(y_best), float(c_best), determined


def _refine_yaw(cost, yaw0: float, c0: float, step: float) -> tuple[float, float]:
    """(cost, yaw) at the bottom of the basin around grid yaw ``yaw0`` (cost ``c0``): bounded
    Brent search over one grid step either side, to 0.01 deg."""
    r = minimize_scalar(cost, bounds=(yaw0 - step, yaw0 + step), method="bounded",
                        options={"xatol": np.radians(0.01)})
    return min((float(r.fun), float(r.x)), (c0, yaw0))


def try_initialise(ctx: InitContext, order: list[int], final: bool = False) -> InitResult | None:
    """Place the node from the initialised neighbours in ``order``, or None (wait).

    Without a common-view edge the yaw must be pinned by the other constraints; a node whose
    yaw is still ambiguous waits for a more helpful message (delayed initialisation) unless
    ``final`` (LTI has otherwise ended), when the best guess is taken.
    """
    for j in order:
        e = ctx.common_views.get(j)
        if e is not None and j in ctx.ranges and _rot_usable(ctx, j):
            return InitResult(_from_common_view(ctx, j, e), "common_view", j, True)
    best: InitResult | None = None
    for j in order:
        det, r = ctx.their_detections.get(j), ctx.ranges.get(j)
        if det is not None and r is not None and _rot_usable(ctx, j):
            t = _camera_ray_point(ctx.camera, ctx.poses[j], det.u_px, r.d_m)
            pose, ok = _best_yaw(ctx, lambda R, t=t: t)
            if ok:
                return InitResult(pose, "seen_by", j, True)
            best = best or InitResult(pose, "seen_by", j, False)
    for j in order:
        det, r = ctx.my_detections.get(j), ctx.ranges.get(j)
        if det is not None and r is not None:
            tj = ctx.poses[j].t

            def pos(R: np.ndarray, det: Detection = det, r: Range = r, tj: np.ndarray = tj) -> np.ndarray:
                # t_j = R b + t_me, with b the point on the camera ray at range d in the body frame
                return tj - _camera_ray_point(ctx.camera, Pose(R, np.zeros(3)), det.u_px, r.d_m)

            pose, ok = _best_yaw(ctx, pos)
            if ok:
                return InitResult(pose, "sees", j, True)
            best = best or InitResult(pose, "sees", j, False)
    return best if final else None


def trilaterate(ctx: InitContext) -> InitResult | None:
    """Last resort after LTI: position from the ranges (Gauss-Newton), yaw from the 1-D search.

    With four or more ranges this is a proper trilateration; with fewer the placement is
    a guess on the spheres (the method says so), which still lets the node inform its
    neighbours: every UAV sends exactly one Init_cmd. Observability analysis flags it.
    """
    anchors = [(ctx.poses[k].t, r.d_m) for k, r in sorted(ctx.ranges.items()) if k in ctx.poses]
    if not anchors:
        return None
    P = np.array([a for a, _ in anchors])
    d = np.array([b for _, b in anchors])
    best = None
    for z_off in (-20.0, 20.0):        # both sides of a flat anchor set (mirror ambiguity)
        x = P.mean(axis=0) + np.array([d.mean() * 0.5, d.mean() * 0.5, z_off])
        for _ in range(30):
            diff = x - P
            n = np.maximum(np.linalg.norm(diff, axis=1), 1e-9)
            J = diff / n[:, None]
            x = x - np.linalg.lstsq(J, n - d, rcond=None)[0]
        res = float(np.sum((np.linalg.norm(x - P, axis=1) - d) ** 2))
        if not np.all(np.isfinite(x)) or np.min(np.linalg.norm(x - P, axis=1) - d) > 10.0 * d.max():
            continue      # Gauss-Newton ran off (too few or degenerate anchors)
        if best is None or res < best[0]:
            best = (res, x)
    if best is None:
        best = (0.0, P[0] + np.array([d[0], 0.0, 0.0]))     # on the first range's sphere
    pose, ok = _best_yaw(ctx, lambda R, t=best[1]: t)
    return InitResult(pose, "trilateration" if len(anchors) >= 4 else "range-guess", -1, ok and len(anchors) >= 4)
