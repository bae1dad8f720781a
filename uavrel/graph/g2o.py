"""Reader for 3-D g2o pose graphs (``VERTEX_SE3:QUAT``, ``EDGE_SE3:QUAT``) and their problems.

Used to validate the solver on the standard benchmarks of /work/shared/data/g2o, whose
published optima (SE-Sync, IJRR 2019) refer to the chordal objective
``f = sum kappa ||R_j - R_i R_ij||_F^2 + tau ||t_j - t_i - R_i t_ij||^2``. Our cost with
``relative_pose_cost="chordal"`` is ``F = f / 2``.

Also a chordal initialisation (relaxed rotations by linear least squares, projected onto
SO(3), then translations by linear least squares), the start SE-Sync's own solver uses.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from uavrel.camera import Camera
from uavrel.graph.factors import RelativePose, kappa_tau
from uavrel.graph.measurements import MeasurementSet
from uavrel.graph.problem import Problem
from uavrel.lie import Pose, R_from_quat, project_so3

#: Placeholder camera for problems without detections (the Problem record requires one).
NO_CAMERA = Camera(1.0, 1.0, 0.0, 0.0, 1, 1, Pose.identity())


@dataclass
class G2oGraph:
    poses: dict[int, Pose]          # initial guess from the VERTEX lines (or the odometry chain)
    edges: list[RelativePose]


def _quat_xyzw(v) -> np.ndarray:
    qx, qy, qz, qw = (float(x) for x in v)
    return R_from_quat(np.array([qw, qx, qy, qz]))


def read_g2o(path: str | Path) -> G2oGraph:
    """Parse a 3-D g2o file; the information is the 21 upper-triangular entries (t first)."""
    poses: dict[int, Pose] = {}
    edges: list[RelativePose] = []
    iu = np.triu_indices(6)
    with open(path) as fh:
        for lineno, line in enumerate(fh, 1):
            tok = line.split()
            if not tok:
                continue
            try:
                if tok[0] == "VERTEX_SE3:QUAT":
                    poses[int(tok[1])] = Pose(_quat_xyzw(tok[5:9]), np.array(tok[2:5], float))
                elif tok[0] == "EDGE_SE3:QUAT":
                    info = np.zeros((6, 6))
                    info[iu] = np.array(tok[10:31], float)
                    info = info + np.triu(info, 1).T
                    edges.append(RelativePose(int(tok[1]), int(tok[2]),
                                              Pose(_quat_xyzw(tok[6:10]), np.array(tok[3:6], float)), info))
            except (ValueError, IndexError) as exc:
                raise ValueError(f"{path}:{lineno}: malformed {tok[0]} line ({exc})") from None
    if not poses and edges:
        poses = chain_initial(edges)
    return G2oGraph(poses, edges)


def chain_initial(edges: list[RelativePose]) -> dict[int, Pose]:
    """Poses by composing edges along a BFS spanning tree from the smallest id."""
    adj: dict[int, list[tuple[int, Pose]]] = {}
    for e in edges:
        adj.setdefault(e.i, []).append((e.j, e.pose))
        adj.setdefault(e.j, []).append((e.i, e.pose.inverse()))
    root = min(adj)
    out = {root: Pose.identity()}
    q = deque([root])
    while q:
        a = q.popleft()
        for b, Z in adj[a]:
            if b not in out:
                out[b] = out[a].compose(Z)
                q.append(b)
    return out


def g2o_problem(g: G2oGraph, cost: str = "chordal", anchor: int | None = None) -> Problem:
    """All poses free except ``anchor`` (default: the smallest id), fixed at its given value."""
    anchor = min(g.poses) if anchor is None else anchor
    free = tuple(i for i in sorted(g.poses) if i != anchor)
    return Problem(free, frozenset({anchor}), MeasurementSet(), NO_CAMERA,
                   relative_poses=tuple(g.edges), relative_pose_cost=cost)


def chordal_initial(g: G2oGraph, anchor: int | None = None) -> dict[int, Pose]:
    """Chordal-relaxation start: min sum kappa ||M_j - M_i R_ij||_F^2 with M_anchor = R_anchor,
    each M projected onto SO(3); then translations by weighted linear least squares."""
    anchor = min(g.poses) if anchor is None else anchor
    ids = [i for i in sorted(g.poses) if i != anchor]
    idx = {i: k for k, i in enumerate(ids)}
    n = len(ids)
    info = np.array([e.information for e in g.edges])
    kappa, tau = kappa_tau(info)
    R_a, t_a = g.poses[anchor].R, g.poses[anchor].t
    # Rotations: rows of M decouple; unknown X (n x 3, one row block per pose) per row r of M:
    # m_j - R_ij^T m_i = 0 for m = row r of M written as a column (M_j^T = R_ij^T M_i^T).
    rows, cols, vals = [], [], []
    rhs = []
    rr = 0
    for e, k in zip(g.edges, kappa):
        w = np.sqrt(k)
        Zt = e.pose.R.T
        b = np.zeros((3, 3))
        for end, A in ((e.j, np.eye(3)), (e.i, -Zt)):
            if end == anchor:
                b -= w * A @ R_a.T
            else:
                c = 3 * idx[end]
                for a in range(3):
                    for bb in range(3):
                        if A[a, bb] != 0.0:
                            rows.append(rr + a); cols.append(c + bb); vals.append(w * A[a, bb])
        rhs.append(b)
        rr += 3
    A = sp.csr_matrix((vals, (rows, cols)), shape=(rr, 3 * n))
    B = np.vstack(rhs)                                 # (rr, 3): columns = rows r of M^T stacked
    N = (A.T @ A).tocsc()
    lu = spla.splu(N)
    X = lu.solve(np.asarray(A.T @ B))                  # (3n, 3): block k = M_k^T
    Rs = {anchor: R_a}
    for i in ids:
        c = 3 * idx[i]
        Rs[i] = project_so3(X[c:c + 3].T)
    # Translations: sqrt(tau) (t_j - t_i) = sqrt(tau) R_i t_ij.
    rows, cols, vals, rhs = [], [], [], []
    for r_i, (e, tt) in enumerate(zip(g.edges, tau)):
        w = np.sqrt(tt)
        b = w * Rs[e.i] @ e.pose.t
        for end, s in ((e.j, 1.0), (e.i, -1.0)):
            if end == anchor:
                b = b - w * s * t_a
            else:
                rows.append(r_i); cols.append(idx[end]); vals.append(w * s)
        rhs.append(b)
    A = sp.csr_matrix((vals, (rows, cols)), shape=(len(g.edges), n))
    T = spla.splu((A.T @ A).tocsc()).solve(np.asarray(A.T @ np.vstack(rhs)))
    out = {anchor: Pose(R_a, t_a)}
    for i in ids:
        out[i] = Pose(Rs[i], T[idx[i]])
    return out


def sesync_objective(g: G2oGraph, poses: dict[int, Pose]) -> float:
    """f (no 1/2) of the SE-Sync paper at ``poses``: an independent check of our chordal cost."""
    info = np.array([e.information for e in g.edges])
    kappa, tau = kappa_tau(info)
    f = 0.0
    for e, k, t in zip(g.edges, kappa, tau):
        Pi, Pj = poses[e.i], poses[e.j]
        f += k * np.sum((Pj.R - Pi.R @ e.pose.R) ** 2) + t * np.sum((Pj.t - Pi.t - Pi.R @ e.pose.t) ** 2)
    return float(f)
