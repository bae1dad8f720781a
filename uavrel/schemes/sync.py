"""One UAV's side of the once-per-round convergecast and broadcast over LTI's BFS tree.

The planner (:mod:`uavrel.schemes.schedule`) ends each round with a *sync cycle*:

* ``coarse_up`` phases, deepest layer first (D, D-1, ..., 2): every initialised UAV of that
  layer sends one :class:`CoarseUp` with its subtree's sums, addressed to its parent -- the
  lowest-id UAV whose Init_cmd said layer ``L - 1`` (the tree LTI built; no extra traffic to
  learn it). UAVs that are not members (LTI's guesses, and with ``members=full`` its
  yaw-ambiguous UAVs) and late-resolved ones relay with zero contribution, so every subtree
  reaches the root;
* ``coarse_down`` phases, layer 1 first: the root decides (:class:`CoarseController`) and
  broadcasts :class:`CoarseDown`; every UAV of the next layers re-broadcasts the first copy it
  heard (any upper neighbour's copy is the same decision, which also covers a lost packet).

So a UAV sends at most two packets per cycle (one up, one down). What travels up is either
the global cost alone (global stopping rule) or the cost with the coarse normal equations
(sparse in cells: 6 gradient numbers per cell, 21 or 36 per Hessian block; the history
directions are one more 6-parameter pseudo-cell), at the current states and, when a step is in
force, the cost alone at the states with it undone (:mod:`uavrel.schemes.coarse`). Every UAV applies an
accepted step to its own pose *and* to its cached copies of its iterating neighbours, so no
state needs resending; for the history directions each UAV also keeps every tracked UAV's last
round increments (its own and its copies').
"""

from __future__ import annotations

from collections import deque

import numpy as np

from uavrel.graph.measurements import MeasurementSet
from uavrel.graph.problem import CompiledProblem, Problem, compile_problem
from uavrel.lie import Pose
from uavrel.schemes.coarse import (
    HIST,
    Cell,
    CellGrid,
    CoarseController,
    CoarseSums,
    Decision,
    Step,
    System,
    apply_coarse,
    coarse_system,
    history_increment,
    history_matrix,
    inverse_step,
    pack_step,
    round_increment,
    shifted,
    unpack_step,
)
from uavrel.schemes.messages import CoarseDown, CoarseUp
from uavrel.schemes.schedule import SYNC_KINDS, PhaseKind


class SyncNode:
    """Per-UAV state of the sync cycles (``node`` is the owning :class:`~uavrel.schemes.node.Node`:
    its neighbourhood and estimate are what a coarse step moves)."""

    def __init__(self, node, coarse: bool, controller: CoarseController | None = None) -> None:
        self.node = node
        self.coarse = coarse
        self.cycle = 0
        self._in_cycle = False
        self.acc: CoarseSums | None = None
        self.down: CoarseDown | None = None
        self.cand: Step | None = None              # the inverse of the step in force, pending its test
        m = node.cfg.coarse_cell_m
        # coarse_shift: cycles alternate between the grid and one staggered by half a cell, so a
        # soft cluster cut by one grid's boundary lies inside a cell of the other
        self.grids = [CellGrid(m)] + ([CellGrid(m, m / 2)] if node.cfg.coarse_shift and m > 0 else [])
        self.cand_grid: CellGrid | None = None     # the grid the step in force was taken in
        self._cells: dict[tuple[CellGrid, int], Cell] = {}
        self.ctrl = (controller or CoarseController(coarse=coarse)) if node.is_root else None
        self.decisions: list[dict] = []            # root only: one record per cycle
        self._cp: CompiledProblem | None = None
        self._built = False
        # history directions (coarse_history > 0): each tracked UAV's last round increments
        self.history = node.cfg.coarse_history if coarse else 0
        self._incs: dict[int, deque] = {}
        self._snap: dict[int, Pose] = {}           # tracked poses when the last cycle ended
        self.cand_right: dict[int, Pose] | None = None   # exact undo of the step's history part

    # ---------------------------------------------------------------- who is who
    @property
    def mover(self) -> bool:
        """Its neighbours count it as iterating, so the coarse step moves it (not the root, not LTI's
        guesses, not a UAV resolved late, which its neighbours do not know as a member)."""
        n = self.node
        return n.initialised and not n.is_root and n.announced_member

    @property
    def grid(self) -> CellGrid:
        """This cycle's grid (every UAV counts the same cycles)."""
        return self.grids[self.cycle % len(self.grids)]

    def cell(self, j: int, grid: CellGrid | None = None) -> Cell:
        """The cell of UAV j: of the position its Init_cmd announced (every UAV agrees)."""
        grid = grid or self.grid
        if (grid, j) not in self._cells:
            n = self.node
            pose = n.init_pose if j == n.uav else n.neighbourhood.heard[j].pose
            self._cells[(grid, j)] = grid.cell(pose.t if pose is not None else np.zeros(3))
        return self._cells[(grid, j)]

    def _cells_of(self, ids, grid: CellGrid | None = None) -> dict[int, Cell]:
        return {j: self.cell(j, grid) for j in ids}

    def _movers_heard(self) -> set[int]:
        n = self.node
        nbhd = n.neighbourhood
        return {j for j in nbhd.heard if nbhd.is_member(j) and j != n.cfg.root}

    def _tracked(self) -> dict[int, Pose]:
        """The poses a coarse step moves here: this UAV's (if it moves) and its copies of movers."""
        n = self.node
        out = {j: n.neighbourhood.states[j] for j in self._movers_heard()}
        if self.mover:
            out[n.uav] = n.pose
        return out

    def _record_round(self) -> None:
        """Start of a cycle: push each tracked UAV's motion since the last cycle ended."""
        for j, pose in self._tracked().items():
            if j in self._snap:
                self._incs.setdefault(j, deque(maxlen=self.history)).appendleft(
                    round_increment(self._snap[j], pose))

    def history_basis(self, ids) -> dict[int, np.ndarray] | None:
        """Per UAV of ``ids``, the basis of its recent round increments (None without history)."""
        if not self.history:
            return None
        return {j: history_matrix(self._incs.get(j, ())) for j in ids}

    def parent(self) -> int | None:
        """Lowest-id UAV whose Init_cmd announced the layer above this one."""
        n = self.node
        if n.layer is None or n.is_root:
            return None
        ups = [j for j, layer in n.neighbourhood.announced_layers().items() if layer == n.layer - 1]
        return min(ups) if ups else None

    def owned(self) -> CompiledProblem | None:
        """The edges this UAV owns: to iterating neighbours (and the root) with a lower id."""
        if self._built:
            return self._cp
        self._built = True
        n = self.node
        n.close_lti()
        if not self.mover:
            return None
        nbhd = n.neighbourhood
        lower = {j for j in self._movers_heard() if j < n.uav}
        root = n.cfg.root
        if root in nbhd.heard:
            lower.add(root)
        ms = nbhd.graph_known.touching(n.uav, lower)
        if not (ms.ranges or ms.detections or ms.common_views):
            return None
        ends = {e.i for e in ms.ranges + ms.detections + ms.common_views} | {
            e.j for e in ms.ranges + ms.detections + ms.common_views}
        free = (n.uav,) + tuple(sorted(ends - {n.uav, root}))
        self._cp = compile_problem(Problem(free=free, fixed=frozenset(ends & {root}),
                                           measurements=MeasurementSet(ms.ranges, ms.detections, ms.common_views),
                                           camera=nbhd.camera, robust=n.cfg.robust))
        return self._cp

    def own_sums(self) -> CoarseSums:
        """This UAV's contribution at its current states (and at the candidate, if pending)."""
        def zero() -> System:
            return System(0.0, self.coarse)

        if not self.mover:
            return CoarseSums(0, zero())
        cp = self.owned()
        cand = self.cand
        if cp is None:
            return CoarseSums(1, zero(), 1 if cand is not None else 0, System(0.0) if cand is not None else None)
        n = self.node
        states = {j: (Pose.identity() if j == n.cfg.root else n.neighbourhood.states[j]) for j in cp.ids if j != n.uav}
        states[n.uav] = n.pose
        free = cp.ids[: cp.n_free]
        cells = self._cells_of(free)
        hist = self.history_basis(free)
        a = coarse_system(cp, states, cells, self.grid, self.coarse, hist)
        if cand is None:
            return CoarseSums(1, a)
        cg = self.cand_grid or self.grid
        moved = shifted(states, free, cand, self._cells_of(free, cg), cg, self.cand_right)
        return CoarseSums(1, a, 1, coarse_system(cp, moved, cells, self.grid, with_grad=False))

    # --------------------------------------------------------------- the phases
    def on_phase(self, kind: PhaseKind) -> None:
        """Every UAV sees every phase: a cycle starts with its first ``coarse_up`` phase."""
        if kind == PhaseKind.COARSE_UP and not self._in_cycle:
            self._in_cycle = True
            self.cycle += 1
            self.acc = CoarseSums(0, System(0.0, self.coarse))
            self.down = None
            if self.history:
                self._record_round()
        elif kind not in SYNC_KINDS:
            if self._in_cycle and self.history:
                self._snap = self._tracked()     # after the decision: the next round starts here
            self._in_cycle = False

    def begin(self, kind: PhaseKind, active: bool):
        """The message to send in this sync phase (or None)."""
        self.on_phase(kind)
        if not active:
            return None
        n = self.node
        if kind == PhaseKind.COARSE_UP:
            p = self.parent()
            if p is None or self.acc is None:
                return None
            s = self.own_sums()
            s.add(self.acc)
            return CoarseUp(n.uav, self.cycle, p, s.n, s.at_x.pack(), s.n_cand,
                            None if s.at_cand is None else s.at_cand.pack())
        if n.is_root and self.down is None and self.acc is not None:
            d = self.ctrl.decide(self.acc)
            self.decisions.append({"cycle": self.cycle, "cost": d.cost, "accept": d.accept, "stop": d.stop,
                                   "n": self.acc.n, "cells": 0 if d.xi is None else len(d.xi),
                                   "step_rad": 0.0 if not d.xi else max(float(np.linalg.norm(v[:3])) for v in d.xi.values()),
                                   "step_m": 0.0 if not d.xi else max(float(np.linalg.norm(v[3:])) for v in d.xi.values())})
            self.down = CoarseDown(n.uav, self.cycle, d.accept, None if d.xi is None else pack_step(d.xi), d.stop)
            self._apply(self.down)
        if self.down is None:
            return None
        m = self.down
        return CoarseDown(n.uav, m.cycle, m.accept, m.xi, m.stop)

    def absorb(self, msg) -> None:
        n = self.node
        if isinstance(msg, CoarseUp):
            if msg.cycle == self.cycle and msg.parent == n.uav and self.acc is not None:
                self.acc.add(CoarseSums(msg.n, System.unpack(msg.at_x), msg.n_cand,
                                        None if msg.at_cand is None else System.unpack(msg.at_cand)))
        elif isinstance(msg, CoarseDown):
            if msg.cycle == self.cycle and self.down is None and not n.is_root:
                self.down = msg
                self._apply(msg)

    def _apply(self, d: CoarseDown) -> None:
        n = self.node
        if d.accept and self.cand is not None:
            self.move_all(self.cand, self.cand_right, self.cand_grid)     # undo last cycle's step
        self.cand, self.cand_right, self.cand_grid = None, None, None
        if d.xi is not None:
            xi = unpack_step(d.xi)
            right = None
            if HIST in xi and self.history:
                right = {j: history_increment(D, xi[HIST]) for j, D in self.history_basis(self._tracked()).items()}
            self.move_all(xi, right)                      # the new step, at once
            self.cand = inverse_step(xi)                   # pending its test next cycle
            self.cand_grid = self.grid
            self.cand_right = None if right is None else {j: h.inverse() for j, h in right.items()}
        if d.stop:
            n.estimate.stopped = True

    def move_all(self, step: Step, right: dict[int, Pose] | None = None, grid: CellGrid | None = None) -> None:
        """Apply a coarse step to this UAV (if it moves) and to its copies of moving neighbours:
        its cell correction (left, cells of ``grid``) and its history part ``right[j]`` (right
        factor; they commute)."""
        n = self.node
        if self.mover:
            n.estimate.pose = self.moved(n.uav, n.pose, step, right, grid)
        states = n.neighbourhood.states
        for j in self._movers_heard():
            states[j] = self.moved(j, states[j], step, right, grid)

    def moved(self, j: int, pose: Pose, step: Step, right: dict[int, Pose] | None = None,
               grid: CellGrid | None = None) -> Pose:
        """UAV ``j``'s ``pose`` after the coarse ``step`` (its cell's correction, then ``right[j]``)."""
        grid = grid or self.grid
        xi = step.get(self.cell(j, grid))
        if xi is not None:
            pose = apply_coarse(pose, xi, grid.pivot(self.cell(j, grid)))
        if right is not None and j in right:
            pose = pose.compose(right[j])
        return pose


def reference_decision(cp: CompiledProblem, states: dict[int, Pose], cand: Step | None,
                       ctrl: CoarseController, cells: dict[int, Cell], grid: CellGrid,
                       coarse: bool = True, hist: dict[int, np.ndarray] | None = None,
                       cand_right: dict[int, Pose] | None = None,
                       cand_cells: tuple[dict[int, Cell], CellGrid] | None = None) -> Decision:
    """The root's decision computed in memory from one global problem (tests compare with it).
    ``cand_cells``: the cells and grid the pending step was taken in (default: this cycle's)."""
    a = coarse_system(cp, states, cells, grid, coarse, hist)
    n = len(cells)      # every mover reported (the controller compares cycles by this count)
    s = CoarseSums(n, a)
    if cand is not None:
        cc, cg = cand_cells or (cells, grid)
        moved = shifted(states, cp.ids[: cp.n_free], cand, cc, cg, cand_right)
        s = CoarseSums(n, a, n, coarse_system(cp, moved, cells, grid, with_grad=False))
    return ctrl.decide(s)
