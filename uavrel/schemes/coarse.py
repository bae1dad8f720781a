"""The two-level (coarse) correction: a global step along the formation's soft modes.

Block-coordinate schemes barely move the slowest error mode, the whole formation turning
about UAV 1 (DESIGN.md "Facts measured on a throwaway numpy prototype"). Once per round the
swarm therefore takes one low-dimensional Gauss-Newton step in the coarse parameters

    xi = [w_p, w_R]  (rad):  t_i <- Exp(w_p) t_i,   R_i <- Exp(w_R) R_i

applied to every iterating (trust FULL, non-root) UAV: ``w_p`` turns all positions about
UAV 1, ``w_R`` turns all orientations (in UAV 1's frame). Their tangent map per UAV is
``[dtheta; dt] = [[0, R_i^T], [-hat(t_i), 0]] xi`` (right perturbation of R, additive t).

The coarse normal equations are a sum over edges, so each UAV contributes ``B^T J^T W J B``
and ``B^T J^T W r`` of the edges it *owns* (edge (i, j) among the iterating UAVs and the root
is owned by max(i, j); every edge once) plus their cost. These small sums (1 + 6 + 21 numbers)
travel up the BFS tree and are added at the root (:mod:`uavrel.schemes.sync`), which decides
with :class:`CoarseController`. Everything here is pure maths on poses and compiled problems.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from uavrel.graph.problem import CompiledProblem
from uavrel.graph.solver import _cost_weights  # the solver's robust cost and IRLS weights, reused as is
from uavrel.lie import Pose, hat, so3_exp

COARSE_DIM = 6
_IU = np.triu_indices(COARSE_DIM)
N_SYSTEM = 1 + COARSE_DIM + len(_IU[0])     # cost, gradient, upper triangle of the Hessian = 28


def coarse_basis(pose: Pose) -> np.ndarray:
    """d [dtheta, dt] / d xi for one UAV (6 x 6)."""
    B = np.zeros((6, COARSE_DIM))
    B[:3, 3:] = pose.R.T
    B[3:, :3] = -hat(pose.t)
    return B


def apply_coarse(pose: Pose, xi: np.ndarray) -> Pose:
    """The coarse step applied to one (non-root) UAV's pose."""
    xi = np.asarray(xi, dtype=float)
    return Pose(so3_exp(xi[3:]) @ pose.R, so3_exp(xi[:3]) @ pose.t)


def pack_system(cost: float, g: np.ndarray | None = None, H: np.ndarray | None = None) -> np.ndarray:
    """[cost] (stop rule only) or [cost, g (6), H upper triangle (21)]."""
    if g is None:
        return np.array([cost], dtype=float)
    return np.concatenate([[cost], g, H[_IU]])


def unpack_system(v: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Inverse of :func:`pack_system` for a full system (cost, g, symmetric H)."""
    g = v[1:1 + COARSE_DIM]
    H = np.zeros((COARSE_DIM, COARSE_DIM))
    H[_IU] = v[1 + COARSE_DIM:]
    H = H + np.triu(H, 1).T
    return float(v[0]), g.copy(), H


def coarse_system(cp: CompiledProblem, states: Mapping[int, Pose], with_grad: bool = True) -> np.ndarray:
    """Packed (cost, g, H) of ``cp``'s factors in the coarse parameters, at ``states``.

    ``cp``'s free ids are the UAVs the coarse step moves; its fixed ids (the root) do not move.
    """
    blocks = cp.with_priors(())
    R, t = cp.gather(states)
    ev = cp.evaluate(blocks, R, t, jac=with_grad)
    cost, w = _cost_weights(cp, blocks, ev)
    if not with_grad:
        return pack_system(cost)
    if cp.n_free == 0 or not blocks:
        return pack_system(cost, np.zeros(COARSE_DIM), np.zeros((COARSE_DIM, COARSE_DIM)))
    h, g = cp.assemble(blocks, ev, w)
    H = cp.h_matrix(h)
    B = np.concatenate([coarse_basis(states[i]) for i in cp.ids[: cp.n_free]], axis=0)   # (6n, 6)
    HB = H @ B
    return pack_system(cost, B.T @ g, B.T @ HB)


def shifted(states: Mapping[int, Pose], movers: Iterable[int], xi: np.ndarray) -> dict[int, Pose]:
    """States with the coarse step applied to ``movers`` (the others unchanged)."""
    out = dict(states)
    for i in movers:
        if i in out:
            out[i] = apply_coarse(out[i], xi)
    return out


@dataclass
class CoarseSums:
    """Partial sums over a subtree: at the current states (``at_x``) and, when a candidate
    step is pending, at the states moved by it (``at_cand``); ``n`` / ``n_cand`` count the
    UAVs that contributed to each, so the root compares like with like when packets are lost."""

    n: int
    at_x: np.ndarray
    n_cand: int = 0
    at_cand: np.ndarray | None = None

    def add(self, o: "CoarseSums") -> None:
        self.n += o.n
        self.at_x = _add(self.at_x, o.at_x)
        if o.at_cand is not None:
            self.n_cand += o.n_cand
            self.at_cand = o.at_cand.copy() if self.at_cand is None else _add(self.at_cand, o.at_cand)


def _add(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if len(a) == len(b):
        return a + b
    n = max(len(a), len(b))                      # a cost-only sum meets a full one: pad with zeros
    return np.pad(a, (0, n - len(a))) + np.pad(b, (0, n - len(b)))


@dataclass(frozen=True)
class Decision:
    """What the root broadcasts down the tree after a convergecast."""

    accept: bool                    # apply the candidate every UAV holds from the last cycle
    xi: np.ndarray | None           # the next candidate (None: no coarse step)
    stop: bool                      # the global stopping rule fired
    cost: float                     # global cost after the decision


@dataclass
class CoarseController:
    """The root's side: accept or reject the pending candidate, the next LM step, the stop rule.

    A candidate xi_k is broadcast in cycle k and tested in cycle k+1: every UAV sends its owned
    cost both at its current states x and at x (+) xi_k in the same packet, so the root accepts
    exactly when the global cost drops (same states, same edges) and then takes the next step
    from the system at the accepted states; a rejected candidate costs nothing more than its
    share of that packet. Damping: Marquardt's ``H + lam diag(H)``, lam /3 on accept, x4 on reject.

    Stop rule: the global cost's relative decrease per cycle stays below ``stop_tol`` for
    ``patience`` consecutive cycles (after at least ``min_cycles``).
    """

    coarse: bool = True
    stop_tol: float = 1e-4
    patience: int = 2
    min_cycles: int = 3
    lam: float = 1e-3
    max_step_rad: float = 0.05
    cand: np.ndarray | None = None
    costs: list[float] = field(default_factory=list)
    accepted: int = 0
    rejected: int = 0
    _flat: int = 0

    def decide(self, s: CoarseSums) -> Decision:
        accept = False
        base = s.at_x
        if self.cand is not None:
            if (s.at_cand is not None and s.n_cand == s.n and len(s.at_cand) == len(s.at_x)
                    and s.at_cand[0] < s.at_x[0]):
                accept, base = True, s.at_cand
                self.accepted += 1
                self.lam = max(self.lam / 3.0, 1e-9)
            else:
                self.rejected += 1
                self.lam = min(self.lam * 4.0, 1e9)
        cost = float(base[0])
        xi = None
        if self.coarse and len(base) == N_SYSTEM:
            xi = self.step(base)
        self.cand = xi
        prev = self.costs[-1] if self.costs else None
        self.costs.append(cost)
        if prev is not None and (prev - cost) <= self.stop_tol * max(cost, 1e-12):
            self._flat += 1
        else:
            self._flat = 0
        stop = len(self.costs) >= self.min_cycles and self._flat >= self.patience
        return Decision(accept, xi, stop, cost)

    def step(self, packed: np.ndarray) -> np.ndarray | None:
        """The damped Gauss-Newton step of a packed system (None if it carries no information)."""
        _, g, H = unpack_system(packed)
        d = np.diagonal(H).copy()
        if not np.all(np.isfinite(H)) or d.max() <= 0.0:
            return None
        d = np.maximum(d, 1e-9 * d.max())
        try:
            xi = np.linalg.solve(H + np.diag(self.lam * d), -g)
        except np.linalg.LinAlgError:
            return None
        n = max(np.linalg.norm(xi[:3]), np.linalg.norm(xi[3:]))
        if n > self.max_step_rad:
            xi *= self.max_step_rad / n
        return xi
