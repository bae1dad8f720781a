"""A 3-D pose graph as flat arrays, its split into robots, and the SE-Sync objective.

The distributed baselines work on arrays (edge endpoints, measured rotations and translations,
SE-Sync weights) rather than on per-edge records, so that a robot's gradient or its linear
system over hundreds of poses is a handful of vectorised numpy operations.

Weights follow BASELINES.md section 0: ``kappa = 3 / (2 tr(Lam_RR^-1))`` and
``tau = 3 / tr(Lam_tt^-1)`` of each g2o information matrix. The objective is the SE-Sync one,
``f = sum kappa ||R_j - R_i R_ij||_F^2 + tau ||t_j - t_i - R_i t_ij||^2`` (no 1/2; dpgo's and
ASAPP's cost is f / 2).

The split (BASELINES.md 7.3) gives robot ``a`` a contiguous run of pose indices; a separator
edge joins poses of two robots.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from uavrel.graph.factors import kappa_tau
from uavrel.graph.g2o import G2oGraph


@dataclass(frozen=True)
class PoseGraph:
    """Poses 0..n-1 (the g2o ids in sorted order) and m directed edges ``i -> j``."""

    ids: tuple[int, ...]          # g2o vertex id of each pose index
    i: np.ndarray                 # (m,) pose index of each edge's first end
    j: np.ndarray                 # (m,) ... and of its second end
    R: np.ndarray                 # (m, 3, 3) measured rotation of j in i's frame
    t: np.ndarray                 # (m, 3) measured translation of j in i's frame
    kappa: np.ndarray             # (m,) rotation weight
    tau: np.ndarray               # (m,) translation weight
    R0: np.ndarray                # (n, 3, 3) the file's initial rotations
    t0: np.ndarray                # (n, 3) the file's initial translations

    @property
    def n(self) -> int:
        return len(self.ids)

    @property
    def m(self) -> int:
        return len(self.i)


def from_g2o(g: G2oGraph) -> PoseGraph:
    """Arrays of a parsed g2o file (ValueError if an edge names a pose with no vertex)."""
    ids = tuple(sorted(g.poses))
    index = {v: k for k, v in enumerate(ids)}
    try:
        i = np.array([index[e.i] for e in g.edges], dtype=np.int64)
        j = np.array([index[e.j] for e in g.edges], dtype=np.int64)
    except KeyError as exc:
        raise ValueError(f"edge names pose {exc.args[0]} that has no vertex") from None
    if not len(i):
        raise ValueError("the pose graph has no edges")
    kappa, tau = kappa_tau(np.array([e.information for e in g.edges]))
    return PoseGraph(ids, i, j, np.array([e.pose.R for e in g.edges]), np.array([e.pose.t for e in g.edges]),
                     kappa, tau, np.array([g.poses[v].R for v in ids]), np.array([g.poses[v].t for v in ids]))


def sesync_cost(pg: PoseGraph, R: np.ndarray, t: np.ndarray) -> float:
    """The SE-Sync objective f (no 1/2) at rotations ``R`` (n,3,3) and translations ``t`` (n,3)."""
    Ri = R[pg.i]
    eR = R[pg.j] - Ri @ pg.R
    et = t[pg.j] - t[pg.i] - np.einsum("mab,mb->ma", Ri, pg.t)
    return float(pg.kappa @ np.einsum("mab,mab->m", eR, eR) + pg.tau @ np.einsum("ma,ma->m", et, et))


@dataclass(frozen=True)
class Split:
    """Which robot owns each pose (robots 0..k-1), and what that makes of the edges."""

    owner: np.ndarray             # (n,) robot of each pose
    robots: int

    def poses(self, a: int) -> np.ndarray:
        """Pose indices of robot ``a``, sorted."""
        return np.flatnonzero(self.owner == a)

    def neighbours(self, pg: PoseGraph) -> dict[int, set[int]]:
        """Robots sharing at least one separator edge with each robot."""
        oi, oj = self.owner[pg.i], self.owner[pg.j]
        out: dict[int, set[int]] = {a: set() for a in range(self.robots)}
        for a, b in zip(oi[oi != oj].tolist(), oj[oi != oj].tolist()):
            out[a].add(b)
            out[b].add(a)
        return out

    def separator(self, pg: PoseGraph) -> np.ndarray:
        """(m,) True for edges whose ends belong to different robots."""
        return self.owner[pg.i] != self.owner[pg.j]

    def referenced(self, pg: PoseGraph, a: int, b: int) -> np.ndarray:
        """Robot ``a``'s poses that robot ``b`` needs: those with an edge to one of ``b``'s poses."""
        oi, oj = self.owner[pg.i], self.owner[pg.j]
        return np.unique(np.concatenate([pg.i[(oi == a) & (oj == b)], pg.j[(oj == a) & (oi == b)]]))

    @cached_property
    def sizes(self) -> list[int]:
        return np.bincount(self.owner, minlength=self.robots).tolist()


def contiguous_split(n: int, robots: int) -> Split:
    """Robot ``a`` owns a contiguous run of pose indices; sizes differ by at most one."""
    if robots < 1 or robots > n:
        raise ValueError(f"--robots {robots}: need 1 to {n} (the graph has {n} poses)")
    owner = np.concatenate([np.full(len(c), a) for a, c in enumerate(np.array_split(np.arange(n), robots))])
    return Split(owner.astype(np.int64), robots)
