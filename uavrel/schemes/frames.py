"""LTI frames (``estimation.lti_frames``, beyond the paper): placing the UAVs a forced yaw would
make guesses in a frame that a later measurement can turn into UAV 1's.

LTI forces a yaw on a UAV that nothing pins down (it sees one anchor and nothing else: every yaw
costs the same). Its descendants are then right relative to it and wrong by the same one unknown,
a rotation about the vertical through that anchor. So such a UAV roots a *frame* (root id,
pivot) instead of guessing, and UAVs placed relative to frame members join the frame. The first
member with its own link to UAVs placed in UAV 1's frame finds the frame's rotation by a 1-D
search (:func:`uavrel.schemes.lti.resolve_frame`), as does a member with a common view to a
member of a frame turning about another pivot (:func:`uavrel.schemes.lti.fix_two_frames`). Every
Init_cmd sent after that carries the rotations its sender knows; a UAV that learns one after its
Init_cmd went out tells it once in a FrameFix (``lti_fix`` phases), so the whole frame learns it.
Receivers turn the frame members' Init_cmds they held into anchors, and members turn themselves
into place. A frame whose rotation nobody learns stays a guess.

:class:`Frames` is one UAV's part of this, plugged into its
:class:`~uavrel.schemes.placement.Placement` (the :class:`FrameOwner` it places).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace
from typing import Protocol

import numpy as np

from uavrel.graph.measurements import CommonView
from uavrel.lie import Pose
from uavrel.schemes.lti import InitContext, InitResult, fix_two_frames, resolve_frame, rotate_about, try_initialise
from uavrel.schemes.messages import TRUST_FRAME, TRUST_FULL, FrameFix, InitCmd
from uavrel.schemes.nodestate import Estimate, Neighbourhood, NodeConfig


class FrameOwner(Protocol):
    """What :class:`Frames` needs of the placement it belongs to."""

    uav: int
    trust: int
    init_method: str | None
    init_sent: bool

    @property
    def member(self) -> bool: ...

    def absorb(self, msg: InitCmd) -> None: ...

    def context(self) -> InitContext: ...

    def refine(self, pose: Pose) -> Pose: ...


class Frames:
    """One UAV's frames: its own (if placed in one), the rotations it knows, and the Init_cmds
    (with their common views) of UAVs placed in frames it cannot yet turn into UAV 1's."""

    def __init__(self, owner: FrameOwner, nbhd: Neighbourhood, est: Estimate, cfg: NodeConfig) -> None:
        self.owner = owner
        self.nbhd = nbhd
        self.est = est
        self.cfg = cfg
        self.enabled = cfg.lti_frames
        self.own: tuple[int, np.ndarray] | None = None    # (root, pivot) of the frame this UAV is placed in
        self.fixes: dict[int, float] = {}                 # frame root -> rotation about its pivot (rad)
        self.held: dict[int, InitCmd] = {}                # frame members' Init_cmds, frame not yet fixed
        self.views: dict[int, CommonView | None] = {}     # ... and this UAV's common views with them
        self._told: set[int] = set()      # frame rotations its Init_cmd or a FrameFix carried
        # searches seek() already ran, so an unchanged one is not rerun each LTI phase: the placed
        # anchors it last tried its own frame against, and (own frame or None, member) pairs
        self._sought_anchors: frozenset[int] = frozenset()
        self._sought: set[tuple[int | None, int]] = set()

    # ---------------------------------------------------------------- status
    @property
    def holding(self) -> bool:
        """Frames are on and some frame member's Init_cmd is held."""
        return self.enabled and bool(self.held)

    @property
    def pending(self) -> bool:
        """The owner sent its Init_cmd and has since learnt a frame rotation it has not told."""
        return self.enabled and self.owner.init_sent and bool(set(self.fixes) - self._told)

    # ---------------------------------------------------------------- telling
    def announce(self) -> tuple[tuple[float, ...] | None, tuple[tuple[int, float], ...]]:
        """What the owner's Init_cmd carries: its frame (root, *pivot) or None, and every known
        rotation (now told)."""
        frame = None if self.own is None else (self.own[0], *(float(x) for x in self.own[1]))
        self._told |= set(self.fixes)
        return frame, tuple(sorted(self.fixes.items()))

    def tell(self) -> FrameFix:
        """A FrameFix with every known rotation (now told)."""
        msg = FrameFix(self.owner.uav, tuple(sorted(self.fixes.items())))
        self._told |= set(self.fixes)
        return msg

    # ---------------------------------------------------------------- hearing
    def hold(self, msg: InitCmd) -> bool:
        """A frame member's Init_cmd: held (a guess) while its frame's rotation is unknown. Returns
        whether it was held; if not, :meth:`fixed` turns it into UAV 1's frame."""
        if msg.frame[0] in self.fixes:
            return False
        j = msg.src
        self.nbhd.guesses[j] = msg       # a guess, unless its frame's rotation becomes known
        self.held[j] = msg
        if self.enabled:
            self.views[j] = self.nbhd.verify_view(j, msg.features)
        return True

    def holds_view(self, j: int) -> bool:
        return j in self.views

    def pop_view(self, j: int) -> CommonView | None:
        """The common view with UAV j verified when its Init_cmd was held."""
        return self.views.pop(j)

    def fixed(self, msg: InitCmd) -> InitCmd:
        """A frame member's Init_cmd turned into UAV 1's frame by the frame's known rotation."""
        root, *pivot = msg.frame
        pose = rotate_about(msg.pose, np.array(pivot), self.fixes[root])
        return replace(msg, pose=pose, trust=TRUST_FULL, frame=None)

    def learn(self, fixes: Iterable[tuple[int, float]]) -> None:
        """Frame rotations heard (first learnt wins): held frame members become anchors, and an
        owner placed in such a frame turns itself into UAV 1's frame."""
        new = False
        for root, psi in fixes:
            if root not in self.fixes:
                self.fixes[root] = float(psi)
                new = True
        if not new:
            return
        for j in sorted(self.held):
            m = self.held[j]
            if m.frame[0] in self.fixes:
                del self.held[j], self.nbhd.guesses[j]
                self.owner.absorb(self.fixed(m))
        est, owner = self.est, self.owner
        if self.own is not None and self.own[0] in self.fixes and est.pose is not None:
            est.pose = rotate_about(est.pose, self.own[1], self.fixes[self.own[0]])
            self.own = None
            owner.trust = TRUST_FULL
            owner.init_method = f"{owner.init_method}>fixed"
            est.stopped = not owner.member

    # ---------------------------------------------------------------- placing
    def try_place(self, full: InitContext) -> bool:
        """Place the owner from the held members of one frame, if they pin its yaw within the frame.

        With anchors placed in UAV 1's frame too (``full``), the frame's rotation is searched
        against them; found, the owner is placed in UAV 1's frame and the rotation learnt.
        Otherwise the owner joins the frame. Returns whether the owner was placed.
        """
        by_root: dict[int, list[int]] = {}
        for j in sorted(self.held):
            by_root.setdefault(self.held[j].frame[0], []).append(j)
        owner, est = self.owner, self.est
        for root, members in sorted(by_root.items()):
            res = try_initialise(self._context(members), members, final=False)
            if res is None or not res.yaw_determined:
                continue
            pivot = np.array(self.held[members[0]].frame[1:])
            if full.poses:
                psi, pose, ok = resolve_frame(full, res.pose, pivot)
                if ok:
                    self.learn([(root, psi)])
                    est.pose = owner.refine(pose)
                    owner.init_method, owner.trust = f"{res.method}-frame-fix", TRUST_FULL
                    return True
            est.pose, self.own, owner.trust = res.pose, (root, pivot), TRUST_FRAME
            owner.init_method = f"{res.method}-in-frame"
            est.stopped = True
            return True
        return False

    def try_root(self, res: InitResult, full: InitContext) -> bool:
        """Root a frame at the owner instead of taking ``res``'s forced yaw, when ``res`` comes from
        seeing the one anchor there is (every yaw fits equally, so the frame turns about that
        anchor; with more anchors the turn would break their constraints). Returns whether it did."""
        if not (self.enabled and not res.yaw_determined and res.method == "sees" and len(full.poses) == 1):
            return False
        owner, est = self.owner, self.est
        est.pose, self.own, owner.trust = res.pose, (owner.uav, full.poses[res.helper].t.copy()), TRUST_FRAME
        owner.init_method, est.stopped = "sees-frame-root", True
        return True

    def _context(self, members: list[int]) -> InitContext:
        """What the owner knows of one frame's members, their poses as the frame has them."""
        me, nbhd = self.owner.uav, self.nbhd
        poses = {j: self.held[j].pose for j in members}
        their = {j: d for j in members for d in self.held[j].detections if d.j == me}
        cvs = {j: e for j, e in self.views.items() if j in poses and e is not None}
        return InitContext(me, poses, nbhd.ranges, nbhd.my_detections, their, cvs, nbhd.camera, None,
                           self.cfg.detection_range_m, self.cfg.miss_penalty)

    def seek(self) -> None:
        """Find a frame's rotation from the owner's side, once it is placed and a frame concerns it.

        In a frame itself, from the placed UAVs heard since (their constraints to the owner, the
        frame's rotation the one unknown), or from a common view with a member of a frame turning
        about another pivot (which fixes both); placed in UAV 1's frame, from each held frame
        member that shares a measurement with the owner (the member's pose as a function of its
        frame's rotation against the owner's own). A rotation found here rides on the owner's
        Init_cmd if that is still to be sent, and turns the frame's members into anchors."""
        if not (self.enabled and self.est.pose is not None and (self.held or self.own is not None)):
            return
        owner, pose = self.owner, self.est.pose
        if self.own is not None:
            full = owner.context()
            if full.poses and frozenset(full.poses) != self._sought_anchors:
                self._sought_anchors = frozenset(full.poses)
                psi, _, ok = resolve_frame(full, pose, self.own[1])
                if ok:
                    self.learn([(self.own[0], psi)])
                    return
            root, pivot = self.own
            for j in sorted(self.held):
                m, e = self.held[j], self.views.get(j)
                if e is None or m.frame[0] == root or np.linalg.norm(np.array(m.frame[1:]) - pivot) < 1.0 \
                        or (root, j) in self._sought:
                    continue
                self._sought.add((root, j))
                psi, psi_j, ok = fix_two_frames(owner.uav, pose, pivot, j, m.pose, np.array(m.frame[1:]), e)
                if ok:
                    self.learn([(root, psi), (m.frame[0], psi_j)])
                    return
            return
        if owner.trust != TRUST_FULL:
            return
        me = {owner.uav: pose}
        nbhd = self.nbhd
        for j in sorted(self.held):
            m = self.held.get(j)
            if m is None or m.frame[0] in self.fixes or (None, j) in self._sought:
                continue
            self._sought.add((None, j))
            e = self.views.get(j)
            ctx = InitContext(
                j, me, {owner.uav: r for r in m.ranges if {r.i, r.j} == {j, owner.uav}},
                {d.j: d for d in m.detections if d.j == owner.uav},
                {owner.uav: d for d in nbhd.my_detections.values() if d.j == j},
                {owner.uav: e} if e is not None else {}, nbhd.camera, None, 0.0, self.cfg.miss_penalty)
            if not (ctx.ranges and (ctx.my_detections or ctx.their_detections or ctx.common_views)):
                continue        # a range alone leaves two turns of the frame
            psi, _, ok = resolve_frame(ctx, m.pose, np.array(m.frame[1:]))
            if ok:
                self.learn([(m.frame[0], psi)])
