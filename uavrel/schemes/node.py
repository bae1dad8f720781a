"""One UAV's estimator as pure step functions, shared by both executors.

A run is a sequence of phases announced by the planner (:mod:`uavrel.schemes.schedule`).
In every phase each node is called twice:

* :meth:`Node.begin_phase` -- if the node is active it computes (an iteration step) and
  returns the radio message to transmit in its TDMA slot (Init_cmd or StateRefresh_cmd);
* :meth:`Node.end_phase` -- it absorbs the messages the link layer delivered to it in
  this phase (sorted by sender id, so the order never depends on the transport) and
  returns a :class:`PhaseReport` for the planner.

The in-process executor calls these in a loop; the swarm agent calls the same methods
between Zenoh messages. Nothing here touches processes, sockets or clocks other than
the injected compute clock (modelled by default, uavrel/workmeter.py) and the thread CPU
clock, read only for the trace (``PhaseReport.cpu_s``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from uavrel.camera import Camera
from uavrel.clock import CpuClock, cpu_time_s
from uavrel.graph.localgraph import LocalGraph, Model, build_local_graph, observation_neighbours
from uavrel.graph.measurements import CommonView, Detection, MeasurementSet, PosePrior, Range
from uavrel.graph.problem import Problem, compile_problem
from uavrel.graph.solver import LMParams, solve
from uavrel.lie import Pose, project_so3
from uavrel.schemes.lti import (
    InitContext, fix_two_frames, resolve_frame, rotate_about, try_initialise, trilaterate,
)
from uavrel.schemes.messages import (
    TRUST_FRAME, TRUST_FULL, TRUST_NONE, TRUST_POSITION, CoarseDown, CoarseUp, FrameFix, InitCmd, Message,
    StateRefresh,
)
from uavrel.schemes.coarse import CoarseController
from uavrel.schemes.sync import SYNC_KINDS, SyncNode
from uavrel.schemes.variants import relax_step
from uavrel.sensors.frontend import Features
from uavrel.workmeter import charge

#: (i, feat_i, j, feat_j, d_ij) -> the verified common-view edge or None.
CommonViewFn = Callable[[int, Features | None, int, Features | None, float | None], CommonView | None]


LTI_GRAPH = "lti_graph"
#: FrameFix broadcasts (estimation.lti_frames): UAVs that learnt a frame rotation after their Init_cmd.
LTI_FIX = "lti_fix"
#: The initialisation phases (schedule.py): LTI proper, its forced and guessing rounds, the frame
#: fixes, and the local-graph build that closes it.
LTI_KINDS = ("lti", "lti_force", "lti_guess", LTI_FIX, LTI_GRAPH)


@dataclass(frozen=True)
class Phase:
    """One phase of the run, as the planner (scheduler) announces it."""

    index: int
    kind: str                      # one of LTI_KINDS | "iterate" | "coarse_up" | "coarse_down"
    active: tuple[int, ...]
    slots: dict[int, int] = field(default_factory=dict)

    @property
    def n_slots(self) -> int:
        return (max(self.slots.values()) + 1) if self.slots else 0


@dataclass(frozen=True)
class PhaseReport:
    uav: int
    phase: int
    begin_s: float                 # compute time of the phase's computation (before transmitting)
    end_s: float                   # compute time spent absorbing the delivered messages
    sent_bytes: int                # size of the radio message it sent (0 if none)
    initialised: bool
    pending_init: bool             # initialised but Init_cmd not yet sent
    layer: int | None
    stopped: bool
    iteration: int
    cost: float | None
    cpu_s: float = 0.0             # measured thread CPU time of both parts (traced beside the charged time)
    pending_fix: bool = False      # knows a frame rotation it has not yet told (estimation.lti_frames)


def objective_settled(prev: float, cost: float, rel_tol: float, abs_tol: float) -> bool:
    """The paper's stopping rule: the change of the local objective under a threshold.

    Relative (``rel_tol``) plus an absolute floor (``abs_tol``, cost units) at numerical zero:
    a node whose local graph it fits exactly sees its cost shrink tenfold each round for ever,
    a relative change of 0.9 (measured on sparse-20: such a node ran every scheme to the round
    limit). The floor sits at numerical zero so that it decides only for such nodes; a larger
    one starts to trade accuracy for time (sparse-20 PBM+RIPPLE: 0.974 m at 1e-8, 0.982 m at
    1e-4, 1.041 m at 1e-2).
    """
    return abs(prev - cost) <= rel_tol * cost + abs_tol


@dataclass(frozen=True)
class NodeConfig:
    model: Model = "pbm"
    root: int = 1
    max_rounds: int = 60
    stop_rel_tol: float = 1e-3
    stop_abs_tol: float = 1e-8
    min_rounds: int = 2
    stop_patience: int = 1              # consecutive settled rounds before stopping (1: the paper's rule)
    prior_sigma_rot_rad: float = 0.17
    prior_sigma_t_m: float = 1.0
    lm: LMParams = LMParams()
    robust: str | None = None
    pbm_gauge: str = "align"          # "align" | "priors" (see _realign)
    detection_range_m: float = 0.0    # for LTI's negative evidence (0: off)
    miss_penalty: float = 6.0
    # beyond the paper (issue 5; uavrel/schemes/variants.py): all off by default
    coarse: bool = False              # two-level correction once per round (schemes/coarse.py)
    coarse_cell_m: float = 0.0        # ... its cells (m); 0: one cell, the formation as a whole
    coarse_shift: bool = False        # ... alternate cycles on a grid staggered by half a cell
    coarse_history: int = 0           # ... plus weights on each UAV's last rounds' increments (0: off; <= 6)
    global_stop: bool = False         # the root's rule on the global cost replaces the per-node rule
    global_stop_tol: float = 1e-4     # relative decrease of the global cost per round
    global_stop_patience: int = 2     # ... below the tolerance this many rounds in a row
    relax: float = 1.0                # over-relaxation of the local step (1: the paper's step)
    momentum: float = 0.0             # heavy-ball weight of the previous local step (0: off)
    polish: bool = False              # PBM: finish each step with an NBM solve of the own pose (see iterate)
    lti_refine: bool = True           # polish each LTI placement with all edges heard (_refine_init)
    lti_frames: bool = False          # place forced UAVs' descendants in a frame LTI can fix later (see Node)
    members: str = "position"         # who iterates: "full" (pinned yaw only) | "position" (also pinned position)

    @property
    def sync(self) -> bool:
        """A once-per-round convergecast runs (for the coarse step and/or the global stop rule)."""
        return self.coarse or self.global_stop


class Node:
    """The estimator state of one UAV."""

    def __init__(self, uav: int, ranges: list[Range], detections: list[Detection], features: Features | None,
                 camera: Camera, cfg: NodeConfig, cv_fn: CommonViewFn, cpu: CpuClock = cpu_time_s) -> None:
        self.uav = uav
        self.cfg = cfg
        self.camera = camera
        self.features = features
        self.cv_fn = cv_fn
        self.cpu = cpu
        self.ranges: dict[int, Range] = {(r.j if r.i == uav else r.i): r for r in ranges}
        self.my_detections: dict[int, Detection] = {d.j: d for d in detections}
        self.known = MeasurementSet(list(ranges), list(detections), [])
        self._known_keys: set[tuple] = {("r", r.i, r.j) for r in ranges} | {("d", d.i, d.j) for d in detections}
        self.is_root = uav == cfg.root
        self.pose: Pose | None = Pose.identity() if self.is_root else None
        self.layer: int | None = 1 if self.is_root else None
        self._linked_layer: int | None = None    # smallest hop heard from a measurement neighbour
        self._radio_layer: int | None = None     # ... from any radio neighbour (fallback)
        self.init_method: str | None = "root" if self.is_root else None
        self.init_sent = False
        self.init_pose: Pose | None = None     # the pose this node's Init_cmd announced
        self.late = False                 # yaw resolved after LTI (_resolve_late): neighbours do not know
        self.announced_trust: int | None = None   # the trust its Init_cmd carried (what neighbours know)
        self.trust = TRUST_FULL           # how LTI placed this node (see messages.InitCmd)
        self.rot_untrusted: set[int] = set()   # neighbours whose yaw LTI could not pin down
        self._guess_msgs: dict[int, InitCmd] = {}
        # LTI frames (estimation.lti_frames; see _try_frame): this node's frame if it is placed in one
        # (root, pivot), the frame rotations it knows, and the Init_cmds (and common views) of UAVs
        # placed in frames it cannot yet turn into UAV 1's
        self.frame: tuple[int, np.ndarray] | None = None
        self.fixes: dict[int, float] = {}
        self._frame_msgs: dict[int, InitCmd] = {}
        self._frame_cvs: dict[int, CommonView | None] = {}
        self._told: set[int] = set()      # frame rotations its Init_cmd or a FrameFix carried
        # searches _seek_fixes already ran, so an unchanged one is not rerun each LTI phase: the
        # placed anchors it last tried its own frame against, and (own frame or None, member) pairs
        self._sought_anchors: frozenset[int] = frozenset()
        self._sought: set[tuple[int | None, int]] = set()
        self.heard: dict[int, InitCmd] = {}
        self.heard_order: list[int] = []
        self.nb_states: dict[int, Pose] = {}
        self.common_views: dict[int, CommonView] = {}
        self.iteration = 0
        self.cost: float | None = None
        self._settled = 0                 # consecutive rounds whose objective change was under the threshold
        self.stopped = self.is_root       # the root's state is fixed: it never iterates
        self.graph: LocalGraph | None = None
        self._compiled = None
        self._last_compute_s = 0.0
        self._last_cpu_s = 0.0            # measured CPU time of begin_phase (traced only)
        self._sent_bytes = 0
        self._last_step: np.ndarray | None = None     # momentum: previous local step (tangent)
        self._polish_cp = None
        self.sync: SyncNode | None = None
        if cfg.sync:
            self.sync = SyncNode(self, cfg.coarse, CoarseController(
                coarse=cfg.coarse, stop_tol=cfg.global_stop_tol if cfg.global_stop else 0.0,
                patience=cfg.global_stop_patience if cfg.global_stop else 10**9))

    # ------------------------------------------------------------------ LTI
    @property
    def initialised(self) -> bool:
        return self.pose is not None

    def init_message(self) -> InitCmd:
        assert self.pose is not None and self.layer is not None
        own_ranges = tuple(sorted(self.ranges.values(), key=lambda r: (r.i, r.j)))
        own_dets = tuple(self.my_detections[k] for k in sorted(self.my_detections))
        self.init_pose = self.pose
        self.announced_trust = self.trust
        frame = None if self.frame is None else (self.frame[0], *(float(x) for x in self.frame[1]))
        self._told |= set(self.fixes)
        return InitCmd(self.uav, self.pose, self.layer, own_ranges, own_dets, self.features, self.trust,
                       frame, tuple(sorted(self.fixes.items())))

    @property
    def pending_fix(self) -> bool:
        """Sent its Init_cmd, and has since learnt a frame rotation it has not told."""
        return self.cfg.lti_frames and self.init_sent and bool(set(self.fixes) - self._told)

    @property
    def guess(self) -> bool:
        """Not estimated: a last-resort guess, or placed in a frame whose rotation it never learnt."""
        return self.trust in (TRUST_NONE, TRUST_FRAME)

    def _learn_layer(self, msg: InitCmd) -> None:
        """Hop count from UAV 1 over the neighbour graph N(i) of the paper's RIPPLE (section V-B3):
        one more than the smallest layer among the Init_cmd senders this node shares a measurement
        with (a range, or a detection either way; a common view needs a range). A sender heard
        over the radio without such a link counts only while no linked one has been heard, so a
        node always has a layer; where every radio neighbour is also ranged, the two agree."""
        j, hop = msg.src, msg.layer + 1
        linked = j in self.ranges or j in self.my_detections or any(d.j == self.uav for d in msg.detections)
        if linked:
            self._linked_layer = hop if self._linked_layer is None else min(self._linked_layer, hop)
        else:
            self._radio_layer = hop if self._radio_layer is None else min(self._radio_layer, hop)
        self.layer = self._linked_layer if self._linked_layer is not None else self._radio_layer

    def _absorb_init(self, msg: InitCmd) -> None:
        j = msg.src
        if j in self.heard or j == self.uav or j in self._guess_msgs:
            return
        if not self.is_root:
            self._learn_layer(msg)
        if msg.fixes:
            self._learn_fixes(msg.fixes)
        if msg.trust == TRUST_FRAME and msg.frame is not None:
            if msg.frame[0] not in self.fixes:
                self._guess_msgs[j] = msg       # a guess, unless its frame's rotation becomes known
                self._frame_msgs[j] = msg
                if self.cfg.lti_frames:
                    self._frame_cvs[j] = self.cv_fn(self.uav, self.features, j, msg.features,
                                                    self._range_between(self.uav, j))
                return
            msg = self._fixed(msg)
        if msg.trust == TRUST_NONE:
            self._guess_msgs[j] = msg       # counted and heard, never built upon
            return
        if msg.trust == TRUST_POSITION:
            self.rot_untrusted.add(j)
        self.heard[j] = msg
        self.heard_order.append(j)
        self.nb_states[j] = msg.pose
        for r in msg.ranges:
            self._add(("r", r.i, r.j), r, self.known.ranges)
        for d in msg.detections:
            self._add(("d", d.i, d.j), d, self.known.detections)
        if j in self._frame_cvs:
            e = self._frame_cvs.pop(j)          # computed when it arrived in its frame
        else:
            e = self.cv_fn(self.uav, self.features, j, msg.features, self._range_between(self.uav, j))
        if e is not None:
            self.common_views[j] = e

    # ------------------------------------------------------------ LTI frames
    def _fixed(self, msg: InitCmd) -> InitCmd:
        """A frame member's Init_cmd turned into UAV 1's frame by the frame's known rotation."""
        root, *pivot = msg.frame
        pose = rotate_about(msg.pose, np.array(pivot), self.fixes[root])
        return replace(msg, pose=pose, trust=TRUST_FULL, frame=None)

    def _learn_fixes(self, fixes) -> None:
        """Frame rotations heard (first learnt wins): held frame members become anchors, and a node
        in such a frame turns itself into UAV 1's frame."""
        new = False
        for root, psi in fixes:
            if root not in self.fixes:
                self.fixes[root] = float(psi)
                new = True
        if not new:
            return
        for j in sorted(self._frame_msgs):
            m = self._frame_msgs[j]
            if m.frame[0] in self.fixes:
                del self._frame_msgs[j], self._guess_msgs[j]
                self._absorb_init(self._fixed(m))
        if self.frame is not None and self.frame[0] in self.fixes and self.pose is not None:
            self.pose = rotate_about(self.pose, self.frame[1], self.fixes[self.frame[0]])
            self.frame = None
            self.trust = TRUST_FULL
            self.init_method = f"{self.init_method}>fixed"
            self.stopped = not self.member

    def _seek_fixes(self) -> None:
        """Find a frame's rotation from this node's side, once placed (``estimation.lti_frames``).

        In a frame itself, from the placed UAVs heard since (their constraints to this node, the
        frame's rotation the one unknown); placed in UAV 1's frame, from each held frame member
        that shares a measurement with this node (the member's pose as a function of its
        frame's rotation against this node's own). A rotation found here rides on this node's
        Init_cmd if that is still to be sent, and turns the frame's members into anchors."""
        if self.frame is not None:
            full = self._context()
            if full.poses and frozenset(full.poses) != self._sought_anchors:
                self._sought_anchors = frozenset(full.poses)
                psi, _, ok = resolve_frame(full, self.pose, self.frame[1])
                if ok:
                    self._learn_fixes([(self.frame[0], psi)])
                    return
            # a common view with a member of another frame turning about another pivot fixes both
            root, pivot = self.frame
            for j in sorted(self._frame_msgs):
                m, e = self._frame_msgs[j], self._frame_cvs.get(j)
                if e is None or m.frame[0] == root or np.linalg.norm(np.array(m.frame[1:]) - pivot) < 1.0 \
                        or (root, j) in self._sought:
                    continue
                self._sought.add((root, j))
                psi, psi_j, ok = fix_two_frames(self.uav, self.pose, pivot, j, m.pose, np.array(m.frame[1:]), e)
                if ok:
                    self._learn_fixes([(root, psi), (m.frame[0], psi_j)])
                    return
            return
        if self.trust != TRUST_FULL or self.pose is None:
            return
        me = {self.uav: self.pose}
        for j in sorted(self._frame_msgs):
            m = self._frame_msgs.get(j)
            if m is None or m.frame[0] in self.fixes or (None, j) in self._sought:
                continue
            self._sought.add((None, j))
            e = self._frame_cvs.get(j)
            ctx = InitContext(
                j, me, {self.uav: r for r in m.ranges if {r.i, r.j} == {j, self.uav}},
                {d.j: d for d in m.detections if d.j == self.uav},
                {self.uav: d for d in self.my_detections.values() if d.j == j},
                {self.uav: e} if e is not None else {}, self.camera, None, 0.0, self.cfg.miss_penalty)
            if not (ctx.ranges and (ctx.my_detections or ctx.their_detections or ctx.common_views)):
                continue        # a range alone leaves two turns of the frame
            psi, _, ok = resolve_frame(ctx, m.pose, np.array(m.frame[1:]))
            if ok:
                self._learn_fixes([(m.frame[0], psi)])

    def _frame_context(self, members: list[int]) -> InitContext:
        """What this node knows of one frame's members, their poses as the frame has them."""
        poses = {j: self._frame_msgs[j].pose for j in members}
        their = {j: d for j in members for d in self._frame_msgs[j].detections if d.j == self.uav}
        cvs = {j: e for j, e in self._frame_cvs.items() if j in poses and e is not None}
        return InitContext(self.uav, poses, self.ranges, self.my_detections, their, cvs, self.camera, None,
                           self.cfg.detection_range_m, self.cfg.miss_penalty)

    def _try_frame(self, full: InitContext) -> bool:
        """Place this node in a frame (``estimation.lti_frames``, beyond the paper).

        LTI forces a yaw on a UAV that nothing pins down (one anchor, seen, nothing else: every yaw
        costs the same). Its descendants are then right relative to it and wrong by the same one
        unknown: a rotation about the vertical through its anchor. Declared as a frame (root,
        pivot) instead of a guess, they are placed in it; the first descendant with its own link
        to placed UAVs finds the rotation by a 1-D search over it (or :meth:`_seek_fixes` does,
        later), becomes placed itself, and carries the rotation in its Init_cmd; a UAV that
        learns it after its Init_cmd went out tells it once in a FrameFix. Every receiver turns
        that frame's members into anchors (sparse-100 seed 1: determined 27 -> 75;
        docs/ARCHITECTURE.md). Returns whether this node was placed.
        """
        by_root: dict[int, list[int]] = {}
        for j in sorted(self._frame_msgs):
            by_root.setdefault(self._frame_msgs[j].frame[0], []).append(j)
        for root, members in sorted(by_root.items()):
            res = try_initialise(self._frame_context(members), members, final=False)
            if res is None or not res.yaw_determined:
                continue
            pivot = np.array(self._frame_msgs[members[0]].frame[1:])
            if full.poses:
                psi, pose, ok = resolve_frame(full, res.pose, pivot)
                if ok:
                    self._learn_fixes([(root, psi)])
                    self.pose = self._refine_init(pose)
                    self.init_method, self.trust = f"{res.method}-frame-fix", TRUST_FULL
                    return True
            self.pose, self.frame, self.trust = res.pose, (root, pivot), TRUST_FRAME
            self.init_method = f"{res.method}-in-frame"
            self.stopped = True
            return True
        return False

    def _add(self, key: tuple, m, lst: list) -> None:
        if key not in self._known_keys:
            self._known_keys.add(key)
            lst.append(m)

    def _range_between(self, a: int, b: int) -> float | None:
        lo, hi = min(a, b), max(a, b)
        for r in self.known.ranges:
            if r.i == lo and r.j == hi:
                return r.d_m
        return None

    def _context(self) -> InitContext:
        their = {}
        for j, msg in self.heard.items():
            for d in msg.detections:
                if d.j == self.uav:
                    their[j] = d
        anchors = {j: p for j, p in self.nb_states.items() if j not in self._guess_msgs}
        return InitContext(self.uav, anchors, self.ranges, self.my_detections, their,
                           self.common_views, self.camera,
                           frozenset(set(anchors) - self.rot_untrusted),
                           self.cfg.detection_range_m, self.cfg.miss_penalty)

    def _try_init(self, final: int) -> None:
        """Try to place this node. ``final``: 0 normal, 1 best yaw allowed, 2 guesses allowed.

        Trust: FULL only when placed from fully trusted anchors with a pinned yaw; POSITION
        when the position does not depend on the (ambiguous) yaw -- seen by a trusted anchor,
        or trilaterated; NONE for anything else (its position came through a guessed yaw).
        Only FULL nodes anchor rotations for others and take part in the iterations.
        """
        frames = self.cfg.lti_frames and bool(self._frame_msgs)
        if self.initialised or not (self.heard or frames or (final >= 2 and self._guess_msgs)):
            return
        full = self._context()
        # anchors: FULL ones for everything, POSITION ones (seen by a trusted node, yaw
        # ambiguous) only where their position alone is used (ranges, my detections of them)
        ctx = full
        order = [j for j in self.heard_order if j in full.poses]
        res = try_initialise(ctx, order, final=final >= 1) if order else None
        trust = TRUST_FULL
        if frames and (res is None or not res.yaw_determined) and self._try_frame(full):
            return
        if self.cfg.lti_frames and final == 1 and res is not None and not res.yaw_determined \
                and res.method == "sees" and len(full.poses) == 1:
            # one anchor, seen, nothing else: every yaw fits equally, so a frame rooted here that
            # turns about that anchor (with more anchors the turn would break their constraints)
            self.pose, self.frame, self.trust = res.pose, (self.uav, full.poses[res.helper].t.copy()), TRUST_FRAME
            self.init_method, self.stopped = "sees-frame-root", True
            return
        if res is not None and not res.yaw_determined:
            trust = TRUST_POSITION if res.method == "seen_by" else TRUST_NONE
        if res is None and final >= 2:
            # ranges alone, to trusted and position-trusted anchors
            res = trilaterate(InitContext(**{**full.__dict__, "rot_ok": None}))
            if res is not None:
                trust = TRUST_POSITION if res.method == "trilateration" else TRUST_NONE
        if res is None and final >= 2:
            # only guesses (or neighbours with a guessed yaw) were heard: a guess itself
            poses = {**full.poses, **{j: m.pose for j, m in self._guess_msgs.items()}}
            ctx = InitContext(**{**full.__dict__, "poses": poses, "rot_ok": None})
            res = try_initialise(ctx, self.heard_order + sorted(self._guess_msgs), final=True) or trilaterate(ctx)
            if res is not None:
                res = type(res)(res.pose, res.method + "-from-guess", res.helper, False)
                trust = TRUST_NONE
        if res is not None:
            self.pose = self._refine_init(res.pose)
            self.init_method = res.method if res.yaw_determined else f"{res.method}-yaw-guess"
            self.trust = trust
            if not self.member:
                self.stopped = True     # keeps LTI's placement; observability flags it

    def _member_trust(self, trust: int | None) -> bool:
        """A UAV placed with this trust iterates and enters its neighbours' graphs (NodeConfig.members)."""
        return trust == TRUST_FULL or (trust == TRUST_POSITION and self.cfg.members == "position")

    @property
    def member(self) -> bool:
        """This node iterates and its neighbours build it into their graphs."""
        return self.is_root or self._member_trust(self.trust)

    @property
    def announced_member(self) -> bool:
        """Its neighbours count it as a member (they only know the trust its Init_cmd carried)."""
        return self.is_root or self._member_trust(self.announced_trust)

    def is_member(self, j: int) -> bool:
        """Neighbour j iterates, as its Init_cmd told (a guess is never in ``heard``)."""
        return j in self.heard and self._member_trust(self.heard[j].trust)

    def _resolve_late(self) -> None:
        """Retry a yaw LTI had to guess, now that every Init_cmd that will come has come.

        A node forced to guess (``lti_force``) often had one trusted neighbour at the time;
        by the end of LTI most of its neighbours are placed, and their positions, detections
        and common views may pin its yaw down (measured on a 100-UAV lattice: guessed yaws
        up to 100 deg off). Only a yaw the trusted anchors now determine is taken; the node
        then iterates as a trusted one. Unless its Init_cmd already made it a member
        (``announced_member``), its neighbours built their graphs without it (they cannot know
        without another message), so it uses their states and gives none (``late``).
        """
        ctx = self._context()
        order = [j for j in self.heard_order if j in ctx.poses]
        res = try_initialise(ctx, order, final=False) if order else None
        if res is None or not res.yaw_determined:
            return
        self.pose = self._refine_init(res.pose)
        self.init_method = f"{self.init_method}>late-{res.method}"
        self.trust = TRUST_FULL
        self.frame = None
        self.stopped = False
        self.late = not self.announced_member

    def _refine_init(self, pose: Pose) -> Pose:
        """Polish the LTI placement with every edge to the initialised neighbours heard so far.

        The single-edge placement of eq. 10 chains the noise of one edge per hop; a short
        solve of this node alone against all its initialised neighbours (held fixed) uses
        every range, detection and common view it already has, at no extra communication.
        ``lti_refine=False`` skips it: the paper's placement as it stands. From that poorer start
        the paper's PBM-below-NBM ordering holds on sparse-20 in 11 of 12 seed/scheme pairs, from
        the refined one in 7 (tools/bench_orderings.py, docs/ARCHITECTURE.md).
        """
        if not self.cfg.lti_refine:
            return pose
        # anchors whose yaw was guessed would pull this placement towards their error
        heard = set(self.heard) - self.rot_untrusted
        ms = self.known.touching(self.uav, heard)
        extra = [e for e in self.common_views.values() if e.i in heard or e.j in heard]
        ms = MeasurementSet(ms.ranges, ms.detections, ms.common_views + extra)
        if not (ms.ranges or ms.detections or ms.common_views):
            return pose
        cp = compile_problem(Problem(free=(self.uav,), fixed=frozenset(heard), measurements=ms, camera=self.camera,
                                     robust=self.cfg.robust))
        states = {j: self.nb_states[j] for j in heard}
        states[self.uav] = pose
        return solve(cp, states, (), LMParams(max_iterations=10, cost_rel_tol=1e-8)).states[self.uav]

    # ------------------------------------------------------------ iteration
    def _finalise_graph(self) -> None:
        """Build the local graph once LTI has ended (all Init_cmds that will come have come)."""
        if self.graph is not None:
            return
        if not self.initialised:
            self._try_init(final=True)
        elif self.trust != TRUST_FULL and not self.is_root:
            self._resolve_late()
        # Who takes part (NodeConfig.members): never LTI's guesses (their positions came through
        # a guessed yaw; inside PBM patches they dragged their determined members along,
        # docs/ARCHITECTURE.md). A yaw-ambiguous UAV with a pinned position does by default: the
        # centralized problem holds it, and its ranges and detections pin its neighbours too.
        cands = {j for j in self.heard if self.is_member(j)}
        # common-view edges among neighbours (PBM): this node holds both feature sets
        if self.cfg.model == "pbm":
            nb = sorted(cands)
            for x, a in enumerate(nb):
                for b in nb[x + 1:]:
                    d = self._range_between(a, b)
                    if d is None:
                        continue
                    e = self.cv_fn(a, self.heard[a].features, b, self.heard[b].features, d)
                    if e is not None:
                        self._add(("c", e.i, e.j), e, self.known.common_views)
        for e in self.common_views.values():
            self._add(("c", e.i, e.j), e, self.known.common_views)
        charge("graph_build")
        neighbours = observation_neighbours(self.uav, self.known, cands)
        self.graph = build_local_graph(self.uav, self.cfg.model, neighbours, self.known, self.cfg.root)
        if self.graph.free and self.initialised:
            self._compiled = compile_problem(Problem(
                free=self.graph.free, fixed=self.graph.fixed, measurements=self.graph.measurements,
                camera=self.camera, prior_ids=self.graph.prior_ids, robust=self.cfg.robust,
            ))
        else:
            self.stopped = True

    def iterate(self) -> StateRefresh | None:
        """One local solve (eq. 11/12/13 are this step under different schedules)."""
        self._finalise_graph()
        if self.stopped or self._compiled is None or self.pose is None:
            return None
        g = self.graph
        assert g is not None
        states = {j: self.nb_states[j] for j in g.neighbours}
        states[self.uav] = self.pose
        if self.cfg.root in g.fixed and self.cfg.root not in states:
            states[self.cfg.root] = Pose.identity()
        priors = [PosePrior(j, self.nb_states[j], self.cfg.prior_sigma_rot_rad, self.cfg.prior_sigma_t_m)
                  for j in g.prior_ids]
        res = solve(self._compiled, states, priors, self.cfg.lm)
        old = self.pose
        self.pose = res.states[self.uav]
        ref = tuple(j for j in g.prior_ids if j not in self._guess_msgs)   # guesses move freely in a patch
        if ref and self.cfg.root not in g.fixed and self.cfg.pbm_gauge == "align":
            self.pose = _realign(self.pose, res.states, self.nb_states, ref)
        if self.cfg.polish and self.cfg.model == "pbm":
            self.pose = self._polish(self.pose)
        if self.cfg.relax != 1.0 or self.cfg.momentum != 0.0:
            self.pose, self._last_step = relax_step(old, self.pose, self.cfg.relax, self.cfg.momentum,
                                                    self._last_step)
        prev, self.cost = self.cost, res.cost
        self.iteration += 1
        if prev is not None and not self.cfg.global_stop:
            settled = objective_settled(prev, res.cost, self.cfg.stop_rel_tol, self.cfg.stop_abs_tol)
            self._settled = self._settled + 1 if settled else 0
            if self.iteration >= self.cfg.min_rounds and self._settled >= self.cfg.stop_patience:
                self.stopped = True
        if self.iteration >= self.cfg.max_rounds:
            self.stopped = True
        return StateRefresh(self.uav, self.iteration, self.pose)

    def _polish(self, pose: Pose) -> Pose:
        """NBM solve of this UAV alone against its neighbours' broadcast states, from ``pose``.

        PBM's fixed point is not the centralized optimum (DESIGN.md); NBM's is (a block-coordinate
        minimiser of the global cost). Finishing every PBM step with an NBM solve keeps PBM's
        faster transient and NBM's fixed point, at no extra communication.
        """
        g = self.graph
        if self._polish_cp is None:
            nb = set(g.neighbours) | ({self.cfg.root} if self.cfg.root in g.fixed else set())
            ms = self.known.touching(self.uav, nb)
            self._polish_cp = compile_problem(Problem(free=(self.uav,), fixed=frozenset(nb), measurements=ms,
                                                      camera=self.camera, robust=self.cfg.robust))
        states = {j: self.nb_states.get(j, Pose.identity()) for j in self._polish_cp.ids[1:]}
        states[self.uav] = pose
        return solve(self._polish_cp, states, (), self.cfg.lm).states[self.uav]

    # ---------------------------------------------------------------- phases
    def begin_phase(self, phase: Phase) -> Message | None:
        """Compute if active; return the message to transmit in this node's slot."""
        t0, c0 = self.cpu(), cpu_time_s()
        charge("node_step")
        msg: Message | None = None
        if self.sync is not None and phase.kind not in SYNC_KINDS:
            self.sync.on_phase(phase.kind)     # a sync cycle ends with the next other phase
        if phase.kind in SYNC_KINDS:
            if self.sync is not None:
                msg = self.sync.begin(phase.kind, self.uav in phase.active)
        elif self.uav in phase.active:
            if phase.kind == "lti":
                if self.initialised and not self.init_sent:
                    msg = self.init_message()
                    self.init_sent = True
            elif phase.kind == "iterate":
                msg = self.iterate()
            elif phase.kind == LTI_FIX and self.pending_fix:
                msg = FrameFix(self.uav, tuple(sorted(self.fixes.items())))
                self._told |= set(self.fixes)
        if phase.kind == LTI_GRAPH:
            self._finalise_graph()      # every node at once; iterate() builds it too if called first
        self._last_compute_s = self.cpu() - t0
        self._last_cpu_s = cpu_time_s() - c0
        return msg

    def note_sent(self, n_bytes: int) -> None:
        """The executor tells the node how many bytes its message took on the wire."""
        self._sent_bytes = n_bytes

    def end_phase(self, phase: Phase, inbox: list[Message]) -> PhaseReport:
        """Absorb delivered messages (sorted by sender) and report."""
        t0, c0 = self.cpu(), cpu_time_s()
        charge("absorb_msg", len(inbox))
        for msg in sorted(inbox, key=lambda m: m.src):
            if isinstance(msg, InitCmd):
                self._absorb_init(msg)
            elif isinstance(msg, StateRefresh) and msg.src in self.nb_states:
                self.nb_states[msg.src] = msg.pose
            elif isinstance(msg, (CoarseUp, CoarseDown)) and self.sync is not None:
                self.sync.absorb(msg)
            elif isinstance(msg, FrameFix) and self.cfg.lti_frames:
                self._learn_fixes(msg.fixes)
        if phase.kind in ("lti", "lti_force", "lti_guess", LTI_FIX):
            self._try_init(final={"lti": 0, "lti_force": 1, "lti_guess": 2, LTI_FIX: 0}[phase.kind])
            if self.cfg.lti_frames and self.initialised and (self._frame_msgs or self.frame is not None):
                self._seek_fixes()
        end_s = self.cpu() - t0
        cpu_s = self._last_cpu_s + cpu_time_s() - c0
        sent, self._sent_bytes = self._sent_bytes, 0
        begin_s, self._last_compute_s, self._last_cpu_s = self._last_compute_s, 0.0, 0.0
        return PhaseReport(
            self.uav, phase.index, begin_s, end_s, sent, self.initialised, self.initialised and not self.init_sent,
            self.layer, self.stopped, self.iteration, self.cost, cpu_s, self.pending_fix,
        )


def _realign(pose: Pose, solved: dict[int, Pose], broadcast: dict[int, Pose], ids: tuple[int, ...]) -> Pose:
    """Undo the rigid motion a root-less PBM patch made as a whole.

    Only the root fixes the gauge; a patch without it is held in place by its neighbour
    priors alone, and whatever rigid motion the solve gives the whole patch is drift, not
    information. The rigid transform that maps the solved neighbours back onto their
    broadcast states (rotation: projection of the summed corrections; translation: mean)
    is applied to this node's result, so it keeps only its place *relative* to them.
    """
    M = np.zeros((3, 3))
    for j in ids:
        M += broadcast[j].R @ solved[j].R.T
    R = project_so3(M)
    t = np.mean([broadcast[j].t - R @ solved[j].t for j in ids], axis=0)
    return Pose(R @ pose.R, R @ pose.t + t)
