"""The two-level (coarse) correction: a low-dimensional step along the formation's soft modes.

Block-coordinate schemes barely move the slow error modes (DESIGN.md "Facts measured on a
throwaway numpy prototype"): the whole formation turning about UAV 1 and, on formations many
hops deep, the drift LTI accumulates hop by hop -- a smooth field of small rotations and
translations that no local solve sees (docs/ARCHITECTURE.md: on the 100-UAV lattice PBM+RIPPLE
ends 5x above the centralized error). Once per round the swarm therefore takes one damped
Gauss-Newton step in *coarse* parameters, the aggregation idea of algebraic multigrid with the
local iterations as the smoother:

* the horizontal plane of UAV 1's frame is cut into square **cells** of ``cell_m`` metres
  centred on UAV 1 (``cell_m = 0``: one cell holding everybody); each UAV belongs to the cell of
  the position its Init_cmd announced, so every UAV knows every neighbour's cell without a
  message;
* each cell c has a rigid correction ``xi_c = [w, tau]`` (rad, m) about its pivot p_c (the
  cell centre, UAV 1's position for the single cell): ``R_i <- Exp(w) R_i``,
  ``t_i <- p_c + Exp(w) (t_i - p_c) + tau``. Its tangent map per UAV is
  ``[dtheta; dt] = [[R_i^T, 0], [-hat(t_i - p_c), I]] xi_c`` (right perturbation of R).

The coarse normal equations are a sum over edges, so each UAV contributes the blocks of
``B^T J^T W J B`` and ``B^T J^T W r`` of the edges it *owns* (edge (i, j) among the iterating
UAVs and the root is owned by max(i, j); every edge once) plus their cost, as a sparse
:class:`System` keyed by cells. These sums travel up the BFS tree and are added at the root
(:mod:`uavrel.schemes.sync`), which decides with :class:`CoarseController`. Two additions
(measured in docs/ARCHITECTURE.md): the grid may alternate by cycle with one staggered
by half a cell (``CellGrid.offset_m``), and a :data:`HIST` pseudo-cell may weight each UAV's last
round increments (right factors, which commute with the cells' left corrections). Everything
here is pure maths on poses and compiled problems.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from uavrel.graph.problem import CompiledProblem
from uavrel.graph.solver import (
    _cost_weights,  # the solver's robust cost and IRLS weights, reused as is
)
from uavrel.lie import Pose, hat, so3_exp, so3_log

COARSE_DIM = 6                         # per cell: rotation w (3), translation tau (3)
_IU = np.triu_indices(COARSE_DIM)
_NU = len(_IU[0])                      # 21: upper triangle of a diagonal block

Cell = tuple[int, int]
Step = dict[Cell, np.ndarray]          # the coarse step: one 6-vector per cell

#: The pseudo-cell of the *history* directions (``coarse_history``): its 6 parameters weight
#: each moving UAV's last :data:`COARSE_DIM` round increments (a subspace acceleration of the
#: local iterations across rounds, Anderson/GMRES-like). Sorted before every geometric cell.
HIST: Cell = (-(1 << 20), 0)


def _f32(v) -> list[float]:
    """Values as the radio carries them (float32: 4 bytes each, ample for a damped GN step).
    Rounding here, not in the codec, keeps the in-process executor bit-identical to the swarm."""
    return [float(x) for x in np.asarray(v, dtype=np.float32).ravel()]


@dataclass(frozen=True)
class CellGrid:
    """Square cells of ``cell_m`` metres in UAV 1's horizontal plane, centred on UAV 1 (shifted by
    ``offset_m`` along both axes: the staggered grid of ``coarse_shift``)."""

    cell_m: float = 0.0                # 0: a single cell (the formation as a whole)
    offset_m: float = 0.0

    def cell(self, t: np.ndarray) -> Cell:
        if self.cell_m <= 0.0:
            return (0, 0)
        o = self.offset_m
        return (math.floor((t[0] - o) / self.cell_m + 0.5), math.floor((t[1] - o) / self.cell_m + 0.5))

    def pivot(self, c: Cell) -> np.ndarray:
        o = self.offset_m if self.cell_m > 0.0 else 0.0
        return np.array([c[0] * self.cell_m + o, c[1] * self.cell_m + o, 0.0])


def coarse_basis(pose: Pose, pivot: np.ndarray) -> np.ndarray:
    """d [dtheta, dt] / d xi_c for one UAV of cell c (6 x 6)."""
    B = np.zeros((6, COARSE_DIM))
    B[:3, :3] = pose.R.T
    B[3:, :3] = -hat(pose.t - pivot)
    B[3:, 3:] = np.eye(3)
    return B


def apply_coarse(pose: Pose, xi: np.ndarray, pivot: np.ndarray) -> Pose:
    """The coarse step of the UAV's cell applied to one (non-root) UAV's pose."""
    xi = np.asarray(xi, dtype=float)
    E = so3_exp(xi[:3])
    return Pose(E @ pose.R, pivot + E @ (pose.t - pivot) + xi[3:])


def inverse_step(xi: Step) -> Step:
    """The step that undoes ``xi``'s cell corrections exactly (same pivots): [-w, -Exp(-w) tau]
    per cell. A history entry is not invertible from its weights alone (the increments it scales
    change every round); its exact inverse is kept per UAV (:func:`history_increment`)."""
    return {c: np.concatenate([-v[:3], -(so3_exp(-v[:3]) @ v[3:])]) for c, v in xi.items() if c != HIST}


# ----------------------------------------------------------------------------- history directions
def round_increment(prev: Pose, now: Pose) -> np.ndarray:
    """A UAV's motion over one round as a body-frame increment ``[log(R_p^T R_n), R_p^T (t_n - t_p)]``.

    Body frame because right multiplication commutes with the cells' corrections (a left
    multiplication), so a step of both is exact in any order and so is its undo."""
    d = prev.inverse().compose(now)
    return np.concatenate([so3_log(d.R), d.t])


def history_matrix(incs: Sequence[np.ndarray]) -> np.ndarray:
    """The 6 x COARSE_DIM basis of one UAV: its increments as columns, newest first, zero-padded."""
    D = np.zeros((6, COARSE_DIM))
    for k, v in enumerate(list(incs)[:COARSE_DIM]):
        D[:, k] = v
    return D


def history_increment(D: np.ndarray, alpha: np.ndarray) -> Pose:
    """The right factor ``h = (Exp(w), tau_b)`` with ``[w, tau_b] = D alpha``: pose <- pose.compose(h)."""
    d = D @ np.asarray(alpha, dtype=float)
    return Pose(so3_exp(d[:3]), d[3:])


# ----------------------------------------------------------------------------- sparse systems
@dataclass
class System:
    """Cost and (optionally) the coarse normal equations, sparse in cells.

    ``g[c]``: gradient of cell c (6); ``H[(a, b)]``: the 6 x 6 block coupling cells a <= b.
    ``full``: carries g and H (the coarse step) or the cost alone (the global stop rule).
    """

    cost: float = 0.0
    full: bool = False
    g: dict[Cell, np.ndarray] = field(default_factory=dict)
    H: dict[tuple[Cell, Cell], np.ndarray] = field(default_factory=dict)

    def add(self, o: System) -> None:
        self.cost += o.cost
        self.full = self.full or o.full
        for c, v in o.g.items():
            self.g[c] = self.g[c] + v if c in self.g else v.copy()
        for k, v in o.H.items():
            self.H[k] = self.H[k] + v if k in self.H else v.copy()

    def copy(self) -> System:
        return System(self.cost, self.full, {c: v.copy() for c, v in self.g.items()},
                      {k: v.copy() for k, v in self.H.items()})

    def pack(self) -> tuple[float, ...]:
        """Wire form: [cost] or [cost, n_g, (cx, cy, g6)..., n_H, (ax, ay, bx, by, block)...]
        with a diagonal block as its upper triangle (21) and an off-diagonal one whole (36);
        the cost stays float64 (the undo test compares costs), the rest is float32."""
        if not self.full:
            return (float(self.cost),)
        out: list[float] = [float(self.cost), float(len(self.g))]
        for c in sorted(self.g):
            out += [float(c[0]), float(c[1]), *_f32(self.g[c])]
        out.append(float(len(self.H)))
        for a, b in sorted(self.H):
            blk = self.H[(a, b)]
            out += [float(a[0]), float(a[1]), float(b[0]), float(b[1])]
            out += _f32(blk[_IU] if a == b else blk)
        return tuple(out)

    @classmethod
    def unpack(cls, v: Iterable[float]) -> System:
        """Inverse of :meth:`pack`; ValueError on a malformed vector (the codec drops it)."""
        v = [float(x) for x in v]
        if not v or not all(math.isfinite(x) for x in v):
            raise ValueError("empty or non-finite coarse sums")
        s = cls(v[0], len(v) > 1)
        if len(v) == 1:
            return s
        k = 1

        def take(n: int) -> list[float]:
            nonlocal k
            if k + n > len(v):
                raise ValueError("truncated coarse sums")
            out = v[k:k + n]
            k += n
            return out

        def count() -> int:
            x = take(1)[0]
            if x < 0 or x != int(x):
                raise ValueError("bad count in coarse sums")
            return int(x)

        def cell() -> Cell:
            a, b = take(2)
            if a != int(a) or b != int(b):
                raise ValueError("bad cell in coarse sums")
            return (int(a), int(b))

        for _ in range(count()):
            c = cell()
            s.g[c] = np.array(take(COARSE_DIM))
        for _ in range(count()):
            a, b = cell(), cell()
            if a == b:
                blk = np.zeros((COARSE_DIM, COARSE_DIM))
                blk[_IU] = take(_NU)
                blk = blk + np.triu(blk, 1).T
            else:
                blk = np.array(take(COARSE_DIM * COARSE_DIM)).reshape(COARSE_DIM, COARSE_DIM)
            if not a <= b or (a, b) in s.H:
                raise ValueError("unordered or repeated block in coarse sums")
            s.H[(a, b)] = blk
        if k != len(v):
            raise ValueError("trailing numbers in coarse sums")
        return s

    def dense(self) -> tuple[list[Cell], np.ndarray, np.ndarray]:
        """Cells (sorted), the stacked gradient and the symmetric Hessian over them."""
        cells = sorted(set(self.g) | {c for k in self.H for c in k})
        ix = {c: n for n, c in enumerate(cells)}
        D = COARSE_DIM * len(cells)
        g = np.zeros(D)
        H = np.zeros((D, D))
        for c, v in self.g.items():
            g[6 * ix[c]: 6 * ix[c] + 6] = v
        for (a, b), blk in self.H.items():
            ia, ib = 6 * ix[a], 6 * ix[b]
            H[ia:ia + 6, ib:ib + 6] = blk
            if a != b:
                H[ib:ib + 6, ia:ia + 6] = blk.T
        return cells, g, H


def pack_step(xi: Step) -> tuple[float, ...]:
    """Wire form of a step: [n, (cx, cy, xi6)...]."""
    out: list[float] = [float(len(xi))]
    for c in sorted(xi):
        out += [float(c[0]), float(c[1]), *_f32(xi[c])]
    return tuple(out)


def unpack_step(v: Iterable[float]) -> Step:
    """Inverse of :func:`pack_step`; ValueError on a malformed vector."""
    v = [float(x) for x in v]
    if not v or not all(math.isfinite(x) for x in v) or v[0] != int(v[0]) or v[0] < 0 \
            or len(v) != 1 + int(v[0]) * (2 + COARSE_DIM):
        raise ValueError("bad coarse step")
    out: Step = {}
    for n in range(int(v[0])):
        o = 1 + n * (2 + COARSE_DIM)
        if v[o] != int(v[o]) or v[o + 1] != int(v[o + 1]):
            raise ValueError("bad cell in coarse step")
        out[(int(v[o]), int(v[o + 1]))] = np.array(v[o + 2: o + 2 + COARSE_DIM])
    return out


def coarse_system(cp: CompiledProblem, states: Mapping[int, Pose], cells: Mapping[int, Cell], grid: CellGrid,
                  with_grad: bool = True, hist: Mapping[int, np.ndarray] | None = None) -> System:
    """The :class:`System` of ``cp``'s factors in the coarse parameters, at ``states``.

    ``cp``'s free ids are the UAVs the coarse step moves (each by its cell's correction, from
    ``cells``); its fixed ids (the root) do not move. ``hist``: each free UAV's history basis
    (:func:`history_matrix`; missing: zero), adding the :data:`HIST` pseudo-cell.
    """
    blocks = cp.with_priors(())
    R, t = cp.gather(states)
    ev = cp.evaluate(blocks, R, t, jac=with_grad)
    cost, w = _cost_weights(cp, blocks, ev)
    if not with_grad:
        return System(cost)
    out = System(cost, True)
    if cp.n_free == 0 or not blocks:
        return out
    h, g = cp.assemble(blocks, ev, w)
    H = cp.h_matrix(h)
    free = cp.ids[: cp.n_free]
    mine = sorted({cells[i] for i in free} | ({HIST} if hist is not None else set()))
    ix = {c: n for n, c in enumerate(mine)}
    B = np.zeros((6 * len(free), COARSE_DIM * len(mine)))
    for k, i in enumerate(free):
        c = ix[cells[i]]
        B[6 * k: 6 * k + 6, 6 * c: 6 * c + 6] = coarse_basis(states[i], grid.pivot(cells[i]))
        if hist is not None and i in hist:
            # d(pose * h(alpha)) / d alpha at 0: rotation (right) D_w, translation (world) R D_tau
            h = 6 * ix[HIST]
            B[6 * k: 6 * k + 3, h: h + COARSE_DIM] = hist[i][:3]
            B[6 * k + 3: 6 * k + 6, h: h + COARSE_DIM] = states[i].R @ hist[i][3:]
    Hc = B.T @ (H @ B)
    gc = B.T @ g
    for a, ca in enumerate(mine):
        out.g[ca] = gc[6 * a: 6 * a + 6].copy()
        for b in range(a, len(mine)):
            blk = Hc[6 * a: 6 * a + 6, 6 * b: 6 * b + 6]
            if a == b or np.any(blk):
                out.H[(ca, mine[b])] = blk.copy()
    return out


def shifted(states: Mapping[int, Pose], movers: Iterable[int], xi: Step, cells: Mapping[int, Cell],
            grid: CellGrid, right: Mapping[int, Pose] | None = None) -> dict[int, Pose]:
    """States with the coarse step applied to ``movers`` (the others, and cells the step does
    not name, unchanged); ``right``: the history part per UAV (right factors), if any."""
    out = dict(states)
    for i in movers:
        if i in out and cells.get(i) in xi:
            out[i] = apply_coarse(out[i], xi[cells[i]], grid.pivot(cells[i]))
        if right is not None and i in out and i in right:
            out[i] = out[i].compose(right[i])
    return out


@dataclass
class CoarseSums:
    """Partial sums over a subtree: at the current states (``at_x``) and, when a candidate
    step is pending, the cost at the states moved by it (``at_cand``); ``n`` / ``n_cand`` count the
    UAVs that contributed to each, so the root compares like with like when packets are lost."""

    n: int
    at_x: System
    n_cand: int = 0
    at_cand: System | None = None

    def add(self, o: CoarseSums) -> None:
        self.n += o.n
        self.at_x.add(o.at_x)
        if o.at_cand is not None:
            self.n_cand += o.n_cand
            if self.at_cand is None:
                self.at_cand = o.at_cand.copy()
            else:
                self.at_cand.add(o.at_cand)


@dataclass(frozen=True)
class Decision:
    """What the root broadcasts down the tree after a convergecast."""

    accept: bool                    # apply the pending candidate (undo last cycle's step)
    xi: Step | None                 # the next step, applied on receipt (None: no coarse step)
    stop: bool                      # the global stopping rule fired
    cost: float                     # global cost after the decision


@dataclass
class CoarseController:
    """The root's side: keep or undo last cycle's step, the next LM step, the stop rule.

    A step xi_k is broadcast in cycle k and applied by every UAV on receipt, so the next round's
    local iterations already smooth from the corrected states (a step tested one cycle later, as
    first built, was stale by a round of local iterations: on the 100-UAV lattice most steps
    failed the test). Every UAV then holds the exact inverse of xi_k as the pending
    *candidate*, and in cycle k+1 sends its owned cost at its current states x and at x with the
    step undone, in the same packet; the root undoes the step (``accept`` the candidate) exactly
    when that gives the lower global cost (same states, same edges), and takes the next step from
    the system at the current states when it keeps the step. With the step undone only its cost is
    known (the undone states' normal equations would double every packet: measured on sparse-100,
    the convergecast's air time dominates the iteration time), so that cycle takes no new step;
    the next cycle starts from the undone states with four times the damping. Damping:
    Marquardt's ``H + lam diag(H)``, lam /3 when a step is kept, x4 when undone; the step is
    scaled so no cell turns more than ``max_step_rad`` or moves more than ``max_step_m`` and no
    history weight exceeds ``max_history_weight``; no step is sent once the stop rule has fired.

    Stop rule: the global cost's relative decrease per cycle stays below ``stop_tol`` for
    ``patience`` consecutive cycles (after at least ``min_cycles``), each cycle compared with the
    last one that summed the same number of UAVs (see ``decide``).
    """

    coarse: bool = True
    stop_tol: float = 1e-4
    patience: int = 2
    min_cycles: int = 3
    lam: float = 1e-3
    max_step_rad: float = 0.05
    max_step_m: float = 20.0
    max_history_weight: float = 100.0   # |alpha| of a history direction (rounds of extrapolation)
    cand: Step | None = None        # the inverse of the step in force, pending its test
    costs: list[float] = field(default_factory=list)
    counts: list[int] = field(default_factory=list)   # UAVs summed into each cycle's cost
    accepted: int = 0               # steps kept
    rejected: int = 0               # steps undone
    _flat: int = 0

    def decide(self, s: CoarseSums) -> Decision:
        accept = False
        base = s.at_x
        if self.cand is not None:
            if s.at_cand is not None and s.n_cand == s.n and s.at_cand.cost < s.at_x.cost:
                accept, base = True, s.at_cand          # undoing the step is better
                self.rejected += 1
                self.lam = min(self.lam * 4.0, 1e9)
            else:
                self.accepted += 1
                self.lam = max(self.lam / 3.0, 1e-9)
        cost = float(base.cost)
        n = s.n_cand if accept else s.n
        # Like with like: a lost cup packet drops its subtree's cost from the sum, so a cycle is
        # judged against the last one that summed as many UAVs; with no such cycle it gives no
        # verdict (neither flat nor moving). Comparing any two cycles, a loss looked like a fall
        # and a recovery like a rise, and under 10% loss the rule never fired.
        prev = next((c for c, k in zip(reversed(self.costs), reversed(self.counts)) if k == n), None)
        self.costs.append(cost)
        self.counts.append(n)
        if prev is not None:
            self._flat = self._flat + 1 if (prev - cost) <= self.stop_tol * max(cost, 1e-12) else 0
        stop = len(self.costs) >= self.min_cycles and self._flat >= self.patience
        # a step only from a complete sum: a lost subtree leaves its cells' H and g partial, and
        # steps from such sums raised the cost (quickstart, 10% loss: 27 -> 81 in one cycle)
        complete = n >= max(self.counts)
        xi = self.step(base) if self.coarse and base.full and complete and not stop else None
        self.cand = None if xi is None else inverse_step(xi)
        return Decision(accept, xi, stop, cost)

    def step(self, system: System) -> Step | None:
        """The damped Gauss-Newton step of a system (None if it carries no information)."""
        cells, g, H = system.dense()
        if not cells:
            return None
        d = np.diagonal(H).copy()
        if not np.all(np.isfinite(H)) or d.max() <= 0.0:
            return None
        d = np.maximum(d, 1e-9 * d.max())
        try:
            x = np.linalg.solve(H + np.diag(self.lam * d), -g)
        except np.linalg.LinAlgError:
            return None
        x = x.reshape(-1, COARSE_DIM)
        geo = np.array([c != HIST for c in cells])
        scale = max(1.0, np.abs(x[~geo]).max(initial=0.0) / self.max_history_weight)
        if geo.any():
            scale = max(scale, np.linalg.norm(x[geo, :3], axis=1).max() / self.max_step_rad,
                        np.linalg.norm(x[geo, 3:], axis=1).max() / self.max_step_m)
        x = x / scale
        return {c: np.array(_f32(x[n])) for n, c in enumerate(cells)}
