"""DGS and ASAPP updates for one pose per UAV on the scenario's mixed measurements.

BASELINES.md 1.6 (DGS) and 2.7 (ASAPP) say how each measurement enters:

* a common-view edge ``(a, b)`` with its UWB range is a pose edge: ``R_ab`` and the scale-restored
  translation ``t_ab = d_ab t_dir_ab`` (both baselines, directly);
* a detection (UAV ``a``'s camera saw ``b``) is a bearing ``b_ab`` in ``a``'s body frame (the pixel
  through ``K^-1`` and the camera mounting; the camera's 10 cm lever arm is neglected). DGS adds it
  to stage 2 as ``[b]x R^_a^T (t_b - t_a) = 0`` (rotation frozen, linear in t); ASAPP as
  ``||p_b - p_a - s_ab Y_a b_ab||^2`` with a scale ``s_ab >= 0`` owned by ``a``;
* a range: DGS linearises it at a position estimate and re-linearises in further stage-2 passes
  ("DGS (range-extended)", 1.6); ASAPP takes a plain Euclidean gradient of
  ``(||p_b - p_a|| - r)^2`` (2.7 option b: not certifiable). Neither is the published algorithm,
  which has pose edges only.

Weights: the SE-Sync form of each sensor's sigma (``kappa = 1 / (2 sigma_R^2)``,
``tau = 1 / sigma_t^2`` with ``sigma_t^2 = (d sigma_dir)^2 + sigma_d^2``); bearings
``1 / (d sigma_px / f)^2`` at the distance ``d`` LTI placed them apart; ranges ``1 / sigma_r^2``.
DGS's pose edges use unit weights by default (the reference runner's), or these
(``weights="information"``). Every cost here uses dpgo's 1/2 convention.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavrel.camera import Camera
from uavrel.graph.measurements import CommonView, Detection, Range
from uavrel.lie import hat, project_so3, so3_exp

_G = hat(np.eye(3))
#: Levenberg damping of a DGS stage-2 solve, relative to the normal matrix's mean diagonal: a UAV
#: whose rows leave a direction free (no rotation edge, a single bearing) keeps its value there.
DAMPING = 1e-9


@dataclass(frozen=True)
class PoseEdge:
    a: int
    b: int
    R: np.ndarray                  # R_ab = R_a^T R_b
    t: np.ndarray                  # t_ab = d_ab t_dir_ab, a's frame
    kappa: float
    tau: float


@dataclass(frozen=True)
class BearingEdge:
    a: int                         # the observer
    b: int
    u: np.ndarray                  # unit bearing of b in a's body frame
    w: float                       # weight of the metric residual (1 / m^2)


@dataclass(frozen=True)
class RangeEdge:
    a: int
    b: int
    d: float
    w: float


@dataclass(frozen=True)
class Edges:
    """The measurements touching one UAV, as the baselines use them."""

    pose: tuple[PoseEdge, ...]
    bearing: tuple[BearingEdge, ...]
    range: tuple[RangeEdge, ...]

    def others(self) -> set[int]:
        return {x for e in (*self.pose, *self.bearing, *self.range) for x in (e.a, e.b)}


def _touching(edges: Iterable, me: int, known: Mapping) -> Iterator[tuple[Any, int]]:
    """The edges of ``me`` whose other end ``o`` is in ``known``, each with ``o``."""
    for e in edges:
        if me in (e.a, e.b):
            o = e.b if e.a == me else e.a
            if o in known:
                yield e, o


def edges_of(me: int, cvs: list[CommonView], dets: list[Detection], ranges: list[Range], camera: Camera,
             positions: Mapping[int, np.ndarray]) -> Edges:
    """Convert the measurements touching ``me`` (``positions``: LTI's, for the bearing weights)."""
    pose = tuple(PoseEdge(c.i, c.j, c.R_ij, c.d_m * np.asarray(c.t_dir_ij),
                          1.0 / (2.0 * c.sigma_rot_rad ** 2),
                          1.0 / ((c.d_m * c.sigma_dir_rad) ** 2 + c.sigma_d_m ** 2))
                 for c in cvs if me in (c.i, c.j) and np.isfinite(c.d_m) and c.d_m > 0)
    bear = []
    f = 0.5 * (camera.fx + camera.fy)
    for d in dets:
        if me not in (d.i, d.j) or d.i not in positions or d.j not in positions:
            continue
        u = np.asarray(camera.bearing_body(np.asarray(d.u_px, dtype=float)), dtype=float).reshape(3)
        dist = max(float(np.linalg.norm(positions[d.j] - positions[d.i])), 1.0)
        bear.append(BearingEdge(d.i, d.j, u / np.linalg.norm(u), 1.0 / (dist * d.sigma_px / f) ** 2))
    rng = tuple(RangeEdge(r.i, r.j, r.d_m, 1.0 / r.sigma_m ** 2) for r in ranges if me in (r.i, r.j))
    return Edges(pose, tuple(bear), rng)


# ------------------------------------------------------------------------------------ DGS
def dgs_rotation(me: int, edges: Edges, M: Mapping[int, np.ndarray], unit: bool = True) -> np.ndarray | None:
    """Stage 1, closed form (BASELINES.md 1.2): the weighted mean of the neighbours' predictions of
    ``M_me`` from the relaxed rotations ``M`` they sent (those absent: not yet initialised, left
    out). None when no neighbour is usable."""
    num, den = np.zeros((3, 3)), 0.0
    for e in edges.pose:
        w = 1.0 if unit else e.kappa
        if e.a == me and e.b in M:
            num += w * M[e.b] @ e.R.T
            den += w
        elif e.b == me and e.a in M:
            num += w * M[e.a] @ e.R
            den += w
    return num / den if den > 0 else None


def _vec_jac(Rl: np.ndarray, Rr: np.ndarray) -> np.ndarray:
    """(9, 3): column k is row-major vec(Rl G_k Rr)."""
    return np.einsum("ab,kbc,cd->adk", Rl, _G, Rr).reshape(9, 3)


def dgs_pose(me: int, edges: Edges, Rhat: Mapping[int, np.ndarray], delta: Mapping[int, np.ndarray],
             t_lin: Mapping[int, np.ndarray], old: np.ndarray, unit: bool = True) -> np.ndarray:
    """Stage 2 (1.3, with 1.6's bearings and ranges): the minimiser over ``delta_me = (theta, t)`` of
    the linearised rows with the neighbours' ``delta`` fixed. ``Rhat``: stage-1 rotations of me and
    the usable neighbours (``delta`` holds exactly the usable ones, and ``me``'s is ``old``);
    ``t_lin``: positions the ranges are linearised at."""
    H = np.zeros((6, 6)); g = np.zeros(6)

    def add(J: np.ndarray, r0: np.ndarray, w: float) -> None:       # residual J x + r0, weight w
        nonlocal H, g
        H += w * J.T @ J
        g -= w * J.T @ r0

    for e, o in _touching(edges.pose, me, delta):
        wR, wt = (1.0, 1.0) if unit else (e.kappa, e.tau)
        Ra, Rb = Rhat[e.a], Rhat[e.b]
        da, db = (old, delta[o]) if e.a == me else (delta[o], old)
        Ja, Jb = _vec_jac(Ra, e.R), -_vec_jac(Rb, np.eye(3))
        cR = (Ra @ e.R - Rb).reshape(9)
        Jta = Ra @ hat(e.t)
        ct = -Ra @ e.t
        J = np.zeros((12, 6)); r0 = np.zeros(12)
        if e.a == me:
            J[:9, :3] = Ja; r0[:9] = cR + Jb @ db[:3]
            J[9:, :3] = Jta; J[9:, 3:] = -np.eye(3); r0[9:] = ct + db[3:]
        else:
            J[:9, :3] = Jb; r0[:9] = cR + Ja @ da[:3]
            J[9:, 3:] = np.eye(3); r0[9:] = ct - da[3:] + Jta @ da[:3]
        add(J[:9], r0[:9], wR)
        add(J[9:], r0[9:], wt)
    for e, o in _touching(edges.bearing, me, delta):
        B = hat(e.u) @ Rhat[e.a].T                                   # B (t_b - t_a) = 0
        J = np.zeros((3, 6))
        if e.a == me:
            J[:, 3:] = -B; r0 = B @ delta[o][3:]
        else:
            J[:, 3:] = B; r0 = -B @ delta[o][3:]
        add(J, r0, e.w)
    for e, o in _touching(edges.range, me, delta):
        if o not in t_lin or me not in t_lin:
            continue
        v = t_lin[e.b] - t_lin[e.a]
        n = float(np.linalg.norm(v))
        if n < 1e-9:
            continue
        u = v / n
        # r - ||t0_b - t0_a|| - u^T((t_b - t0_b) - (t_a - t0_a)) = d - u^T (t_b - t_a), up to the sign
        J = np.zeros((1, 6))
        if e.b == me:
            J[0, 3:] = u; r0 = np.array([-u @ delta[o][3:] - e.d])
        else:
            J[0, 3:] = -u; r0 = np.array([u @ delta[o][3:] - e.d])
        add(J, r0, e.w)
    mu = DAMPING * max(float(np.trace(H)) / 6.0, 1.0)
    return np.linalg.solve(H + mu * np.eye(6), g + mu * old)


def retract(Rhat: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``R = Rhat Exp(theta)``, ``t``."""
    return Rhat @ so3_exp(delta[:3]), np.array(delta[3:], dtype=float)


# ------------------------------------------------------------------------------------ ASAPP
@dataclass
class AsappVars:
    """One UAV's ASAPP variables: ``Y`` (O(3)), ``p`` and the scales of its own bearings."""

    Y: np.ndarray
    p: np.ndarray
    s: dict[int, float]


def asapp_gradient(me: int, edges: Edges, X: Mapping[int, tuple[np.ndarray, np.ndarray]],
                   s_of: Mapping[tuple[int, int], float]) -> tuple[np.ndarray, np.ndarray, dict[int, float]]:
    """Euclidean gradient of the 1/2-convention cost over ``me``'s variables. ``X``: ``(Y, p)`` of
    me and the neighbours (copies); ``s_of[(a, b)]``: bearing scales (me's own and the copies)."""
    Y, p = X[me]
    gY = np.zeros((3, 3)); gp = np.zeros(3); gs: dict[int, float] = {}
    for e, o in _touching(edges.pose, me, X):
        Ya, pa = X[e.a]; Yb, pb = X[e.b]
        ER = Yb - Ya @ e.R
        et = pb - pa - Ya @ e.t
        if e.a == me:
            gY += -e.kappa * ER @ e.R.T - e.tau * np.outer(et, e.t)
            gp += -e.tau * et
        else:
            gY += e.kappa * ER
            gp += e.tau * et
    for e, o in _touching(edges.bearing, me, X):
        if (e.a, e.b) not in s_of:
            continue
        Ya, pa = X[e.a]; pb = X[e.b][1]
        s = s_of[(e.a, e.b)]
        r = pb - pa - s * Ya @ e.u
        if e.a == me:
            gp += -e.w * r
            gY += -e.w * s * np.outer(r, e.u)
            gs[e.b] = -e.w * float(r @ (Ya @ e.u))
        else:
            gp += e.w * r
    for e, o in _touching(edges.range, me, X):
        v = X[e.b][1] - X[e.a][1]
        n = float(np.linalg.norm(v))
        if n < 1e-9:
            continue
        dv = e.w * (n - e.d) * v / n                                 # d/d p_b of 1/2 w (n - d)^2
        gp += dv if e.b == me else -dv
    return gY, gp, gs


def asapp_step(v: AsappVars, gY: np.ndarray, gp: np.ndarray, gs: Mapping[int, float], gamma: float) -> float:
    """Riemannian gradient step on O(3) x R^3 (polar retraction) and a projected step on the scales;
    returns the Riemannian gradient's norm."""
    S = v.Y.T @ gY
    rY = gY - v.Y @ (0.5 * (S + S.T))
    U, _, Vt = np.linalg.svd(v.Y - gamma * rY)
    v.Y = U @ Vt
    v.p = v.p - gamma * gp
    for j, g in gs.items():
        v.s[j] = max(0.0, v.s[j] - gamma * g)
    return float(np.sqrt(np.sum(rY * rY) + gp @ gp + sum(g * g for g in gs.values())))


def asapp_lipschitz(me: int, edges: Edges) -> float:
    """An upper bound on the Lipschitz constant of ``me``'s block gradient (sum of its edges'
    curvatures, the Gershgorin bound): ``step x`` this above 1 may diverge."""
    L = 0.0
    for e in edges.pose:
        L += e.kappa + e.tau * (1.0 + float(e.t @ e.t)) if e.a == me else e.kappa + e.tau
    for e in edges.bearing:
        L += e.w * (2.0 if e.a == me else 1.0)
    for e in edges.range:
        L += e.w
    return L


def rounded(v: AsappVars) -> tuple[np.ndarray, np.ndarray]:
    """This UAV's pose from its relaxed variables: ``Y`` projected onto SO(3) (locally: the global
    sign fix of BASELINES.md 2.5 needs every block, and a DGS start keeps det > 0)."""
    return project_so3(v.Y), v.p.copy()
