"""Which nodes the measurements determine: null space and marginals of the information matrix.

At a solution, H = J^T J over the free poses (root fixed). Directions with (relative)
eigenvalue below ``rel_tol`` are not determined by the measurements; a node whose
rotation (or position) coordinates carry weight in such a direction is flagged. This is
the general form of DESIGN.md's rule of thumb (a node with neither a common-view edge nor
two of its own detections has an unobservable rotation).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from uavrel.graph.problem import CompiledProblem
from uavrel.graph.solver import information_matrix
from uavrel.lie import Pose


#: A node counts as determined only if its marginal standard deviations at the solution
#: (from the pseudo-inverse of the information matrix) stay below these: a node this weakly
#: held is numerically undetermined (its error then says nothing about a scheme). Chains of
#: ranges and vision edges across a 100-UAV formation give honest stds of several metres.
MAX_ROT_STD_DEG = 30.0
MAX_POS_STD_M = 50.0
#: ... and *well* determined below these. Between the two limits a node's error is dominated by
#: the measurement noise along its soft directions (sparse-100 seed 3: the centralized optimum is
#: 16.6 m from the truth over the 55 determined UAVs, 1.06 m over the 42 well-determined ones),
#: so summaries report both.
WELL_ROT_STD_DEG = 5.0
WELL_POS_STD_M = 5.0


@dataclass(frozen=True)
class Observability:
    rotation_undetermined: tuple[int, ...]
    position_undetermined: tuple[int, ...]
    rot_std_deg: dict[int, float] = None  # type: ignore[assignment]
    pos_std_m: dict[int, float] = None  # type: ignore[assignment]

    def determined(self, ids) -> list[int]:
        bad = set(self.rotation_undetermined) | set(self.position_undetermined)
        return [i for i in ids if i not in bad]

    def well_determined(self, ids) -> list[int]:
        """Determined, with marginal stds within :data:`WELL_ROT_STD_DEG` / :data:`WELL_POS_STD_M`."""
        rot, pos = self.rot_std_deg or {}, self.pos_std_m or {}
        return [i for i in self.determined(ids)
                if rot.get(i, 0.0) <= WELL_ROT_STD_DEG and pos.get(i, 0.0) <= WELL_POS_STD_M]

    def to_dict(self) -> dict:
        return {"rotation_undetermined": list(self.rotation_undetermined),
                "position_undetermined": list(self.position_undetermined),
                "n_rotation_undetermined": len(self.rotation_undetermined),
                "n_position_undetermined": len(self.position_undetermined),
                "rot_std_deg": {str(k): v for k, v in (self.rot_std_deg or {}).items()},
                "pos_std_m": {str(k): v for k, v in (self.pos_std_m or {}).items()},
                "max_rot_std_deg": MAX_ROT_STD_DEG, "max_pos_std_m": MAX_POS_STD_M,
                "well_rot_std_deg": WELL_ROT_STD_DEG, "well_pos_std_m": WELL_POS_STD_M}


def analyse(cp: CompiledProblem, free: tuple[int, ...], states: Mapping[int, Pose],
            rel_tol: float = 1e-12, weight_tol: float = 0.05) -> Observability:
    """Flag nodes touched by (near) null directions of H."""
    H = information_matrix(cp, states)
    if H.size == 0:
        return Observability((), ())
    H = 0.5 * (H + H.T)
    w, V = np.linalg.eigh(H)
    scale = max(float(w[-1]), 1e-300)
    is_null = w < rel_tol * scale
    null = V[:, is_null]
    inv_w = np.where(is_null, 0.0, 1.0 / np.where(is_null, 1.0, w))
    cov_diag = (V**2) @ inv_w          # diagonal of the pseudo-inverse
    rot, pos = [], []
    rot_std, pos_std = {}, {}
    for k, i in enumerate(free):
        rot_std[i] = float(np.degrees(np.sqrt(np.sum(cov_diag[6 * k: 6 * k + 3]))))
        pos_std[i] = float(np.sqrt(np.sum(cov_diag[6 * k + 3: 6 * k + 6])))
        # projection of the node's coordinates onto the null space (independent of its basis)
        r_null = null.size and np.linalg.norm(null[6 * k: 6 * k + 3]) > weight_tol
        p_null = null.size and np.linalg.norm(null[6 * k + 3: 6 * k + 6]) > weight_tol
        if r_null or rot_std[i] > MAX_ROT_STD_DEG:
            rot.append(i)
        if p_null or pos_std[i] > MAX_POS_STD_M:
            pos.append(i)
    return Observability(tuple(rot), tuple(pos), rot_std, pos_std)
