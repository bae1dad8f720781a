"""One UAV's side of LTI (Locating Then Informing, section IV-B): placing itself from the
Init_cmds it hears, with what trust, and the one Init_cmd it sends.

The geometry of one placement is in :mod:`uavrel.schemes.lti`; this module decides when a node
tries, from which neighbours, and what the result is worth:

* **Delayed initialisation.** A node places itself only from a range and a visual link to a
  fully trusted neighbour; otherwise it waits (:attr:`Resort.WAIT`). When no Init_cmd is pending
  the planner lets waiting nodes with a visual link take their best yaw (``lti_force``,
  :attr:`Resort.BEST_YAW`) and then the rest guess (``lti_guess``, :attr:`Resort.GUESS`).
* **Trust** (:mod:`uavrel.schemes.messages`): FULL when placed from fully trusted anchors with a
  pinned yaw; POSITION when the position does not depend on an ambiguous yaw (seen by a trusted
  anchor, or trilaterated); NONE for anything that went through a guessed yaw. Only FULL nodes
  anchor rotations for others; FULL and POSITION nodes iterate (``NodeConfig.members``).
* **Layer**: the hop count from UAV 1, one more than the smallest layer among the Init_cmd
  senders this node shares a measurement with.
* **Refinement**: each placement is polished by a short solve of the node alone against every
  initialised neighbour it has heard (``estimation.lti_refine``).
* **GNSS** (``sensors.gnss``, section VI-F): a UAV with a fix takes it as its position once LTI
  has placed and polished it (rotation from LTI), so its Init_cmd announces the fix and its
  neighbours build on it; with ``gnss_prior`` the polish also holds the fix as a prior.
* **Late resolution**: when LTI closes, a node that had to guess its yaw retries once with
  everything it has heard (:meth:`Placement.close`).
* **Frames** (``estimation.lti_frames``): :mod:`uavrel.schemes.frames`.
"""

from __future__ import annotations

from enum import IntEnum

from uavrel.graph.measurements import MeasurementSet, PosePrior
from uavrel.graph.problem import Problem, compile_problem
from uavrel.graph.solver import LMParams, solve
import numpy as np

from uavrel.lie import Pose
from uavrel.schemes.frames import Frames
from uavrel.schemes.lti import InitContext, trilaterate, try_initialise
from uavrel.schemes.online import into_root_frame
from uavrel.schemes.messages import TRUST_FRAME, TRUST_FULL, TRUST_NONE, TRUST_POSITION, FrameFix, InitCmd
from uavrel.schemes.nodestate import Estimate, Neighbourhood, NodeConfig, member_trust


class Resort(IntEnum):
    """How far a node may go to place itself when no helpful message has placed it."""

    WAIT = 0        # the paper's rule: a range and a visual link to a trusted anchor, else wait
    BEST_YAW = 1    # a visual link suffices: take the best yaw (lti_force, and when LTI closes)
    GUESS = 2       # anything: ranges alone, or neighbours that are guesses themselves (lti_guess)


class Placement:
    """Where LTI puts one UAV: its pose (in the shared :class:`Estimate`), trust, layer and method,
    and the Init_cmd that tells its neighbours."""

    def __init__(self, uav: int, cfg: NodeConfig, nbhd: Neighbourhood, est: Estimate) -> None:
        self.uav = uav
        self.cfg = cfg
        self.nbhd = nbhd
        self.est = est
        self.is_root = uav == cfg.root
        self.layer: int | None = 1 if self.is_root else None
        self._linked_layer: int | None = None    # smallest hop heard from a measurement neighbour
        self._radio_layer: int | None = None     # ... from any radio neighbour (fallback)
        self.init_method: str | None = "root" if self.is_root else None
        self.trust = TRUST_FULL
        self.init_sent = False
        self.init_pose: Pose | None = None         # the pose this node's Init_cmd announced
        self.announced_trust: int | None = None    # the trust its Init_cmd carried (what neighbours know)
        self.late = False           # yaw resolved when LTI closed: its neighbours do not know it as a member
        self.frames = Frames(self, nbhd, est, cfg)
        self.hint: Pose | None = None    # a carried estimate to re-anchor (resume with reanchor)
        self._root_pending = False       # ... still in UAV 1's frame of the last period (predict: odometry)
        self._hint_layer: int | None = None   # ... and its last layer, kept if it hears nobody

    def resume(self, pose: Pose, layer: int | None, trust: int, reanchor: bool = False,
               root_pending: bool = False) -> None:
        """Start a new period from the last one's estimate (schemes/online.py), with the trust LTI
        gave it; its Init_cmd is still to be sent (its new measurements).

        ``reanchor`` false: placed at ``pose`` at once; its layer is the last period's until the
        Init_cmds it hears give a new one. ``reanchor`` true: ``pose`` is a hint; the node places
        itself in LTI's order -- once it hears a trusted neighbour it shares a measurement with -- at
        the hint polished against every neighbour heard (:meth:`refine`, no yaw search, no eq. 10
        placement), so the frame is pinned again hop by hop from UAV 1 as in the first period.
        ``root_pending`` (``predict: odometry``, reanchor only): ``pose`` is moved into UAV 1's new
        frame by UAV 1's displacement, relayed in the Init_cmds, when the node places itself."""
        if self.is_root:
            return
        self.trust = trust
        self.init_method = "carried"
        if reanchor:
            self.hint, self._hint_layer, self._root_pending = pose, layer, root_pending
            return
        self.est.pose = pose
        self.est.carried = self.carried_prior(pose)
        self.est.stopped = False
        self.layer = layer

    # ---------------------------------------------------------------- status
    @property
    def initialised(self) -> bool:
        return self.est.pose is not None

    @property
    def guess(self) -> bool:
        """Not estimated: a last-resort guess, or placed in a frame whose rotation it never learnt."""
        return self.trust in (TRUST_NONE, TRUST_FRAME)

    @property
    def member(self) -> bool:
        """This node iterates and its neighbours build it into their graphs."""
        return self.is_root or member_trust(self.trust, self.cfg.members)

    @property
    def announced_member(self) -> bool:
        """Its neighbours count it as a member (they only know the trust its Init_cmd carried)."""
        return self.is_root or member_trust(self.announced_trust, self.cfg.members)

    @property
    def pending_fix(self) -> bool:
        """Sent its Init_cmd, and has since learnt a frame rotation it has not told."""
        return self.frames.pending

    # ---------------------------------------------------------------- sending
    def init_message(self) -> InitCmd:
        """This node's Init_cmd: its pose, layer, own measurements, features, trust and frame."""
        pose = self.est.pose
        assert pose is not None and self.layer is not None
        own_ranges = tuple(sorted(self.nbhd.ranges.values(), key=lambda r: (r.i, r.j)))
        own_dets = tuple(self.nbhd.my_detections[k] for k in sorted(self.nbhd.my_detections))
        self.init_pose = pose
        self.announced_trust = self.trust
        frame, fixes = self.frames.announce()
        return InitCmd(self.uav, pose, self.layer, own_ranges, own_dets, self.nbhd.features, self.trust,
                       frame, fixes, self.nbhd.root_motion)

    def announce(self) -> InitCmd | None:
        """The Init_cmd to send in an LTI phase: once, as soon as the node is placed."""
        if not self.initialised or self.init_sent:
            return None
        msg = self.init_message()
        self.init_sent = True
        return msg

    def frame_fix(self) -> FrameFix | None:
        """The FrameFix to send in an ``lti_fix`` phase, if it has a rotation to tell."""
        return self.frames.tell() if self.pending_fix else None

    # ---------------------------------------------------------------- hearing
    def absorb(self, msg: InitCmd | FrameFix) -> None:
        """An Init_cmd (the first from each UAV counts) or a FrameFix delivered to this node."""
        if isinstance(msg, FrameFix):
            if self.cfg.lti_frames:
                self.frames.learn(msg.fixes)
            return
        j = msg.src
        if msg.root_motion is not None and self.nbhd.root_motion is None and not self.is_root:
            self.nbhd.root_motion = msg.root_motion      # UAV 1's displacement, relayed
        if self.nbhd.knows(j):
            return
        if not self.is_root:
            self._learn_layer(msg)
        if msg.fixes:
            self.frames.learn(msg.fixes)
        if msg.trust == TRUST_FRAME and msg.frame is not None:
            if self.frames.hold(msg):
                return
            msg = self.frames.fixed(msg)
        if msg.trust == TRUST_NONE:
            self.nbhd.guesses[j] = msg       # counted and heard, never built upon
            return
        self.nbhd.hear(msg)
        if self.frames.holds_view(j):
            e = self.frames.pop_view(j)      # verified when it arrived in its frame
        else:
            e = self.nbhd.verify_view(j, msg.features)
        if e is not None:
            self.nbhd.common_views[j] = e

    def _learn_layer(self, msg: InitCmd) -> None:
        """Hop count from UAV 1 over the neighbour graph N(i) of the paper's RIPPLE (section V-B3):
        one more than the smallest layer among the Init_cmd senders this node shares a measurement
        with (a range, or a detection either way; a common view needs a range). A sender heard
        over the radio without such a link counts only while no linked one has been heard, so a
        node always has a layer; where every radio neighbour is also ranged, the two agree."""
        j, hop = msg.src, msg.layer + 1
        linked = j in self.nbhd.ranges or j in self.nbhd.my_detections or any(d.j == self.uav for d in msg.detections)
        if linked:
            self._linked_layer = hop if self._linked_layer is None else min(self._linked_layer, hop)
        else:
            self._radio_layer = hop if self._radio_layer is None else min(self._radio_layer, hop)
        self.layer = self._linked_layer if self._linked_layer is not None else self._radio_layer

    # ---------------------------------------------------------------- placing
    def context(self) -> InitContext:
        """What this node knows for placing itself: every anchor heard (guesses left out)."""
        their = {}
        for j, msg in self.nbhd.heard.items():
            for d in msg.detections:
                if d.j == self.uav:
                    their[j] = d
        anchors = self.nbhd.anchors()
        return InitContext(self.uav, anchors, self.nbhd.ranges, self.nbhd.my_detections, their,
                           self.nbhd.common_views, self.nbhd.camera,
                           frozenset(set(anchors) - self.nbhd.rot_untrusted),
                           self.cfg.detection_range_m, self.cfg.miss_penalty)

    def end_lti_phase(self, resort: Resort) -> None:
        """After an LTI phase's messages: try to place this node, then look for frame rotations."""
        self.try_place(resort)
        self.frames.seek()

    def try_place(self, resort: Resort) -> None:
        """Try to place this node, going no further than ``resort`` (trust as the module doc says)."""
        if self.hint is not None and not self.initialised:
            self._place_hint(resort)
            return
        frames = self.frames.holding
        if self.initialised or not (self.nbhd.heard or frames or (resort >= 2 and self.nbhd.guesses)):
            return
        full = self.context()
        # anchors: FULL ones for everything, POSITION ones (seen by a trusted node, yaw
        # ambiguous) only where their position alone is used (ranges, my detections of them)
        ctx = full
        order = [j for j in self.nbhd.heard_order if j in full.poses]
        res = try_initialise(ctx, order, final=resort >= 1) if order else None
        trust = TRUST_FULL
        if frames and (res is None or not res.yaw_determined) and self.frames.try_place(full):
            return
        if resort == 1 and res is not None and self.frames.try_root(res, full):
            return
        if res is not None and not res.yaw_determined:
            trust = TRUST_POSITION if res.method == "seen_by" else TRUST_NONE
        if res is None and resort >= 2:
            # ranges alone, to trusted and position-trusted anchors
            res = trilaterate(InitContext(**{**full.__dict__, "rot_ok": None}))
            if res is not None:
                trust = TRUST_POSITION if res.method == "trilateration" else TRUST_NONE
        if res is None and resort >= 2:
            # only guesses (or neighbours with a guessed yaw) were heard: a guess itself
            poses = {**full.poses, **{j: m.pose for j, m in self.nbhd.guesses.items()}}
            ctx = InitContext(**{**full.__dict__, "poses": poses, "rot_ok": None})
            res = try_initialise(ctx, self.nbhd.heard_order + sorted(self.nbhd.guesses), final=True) \
                or trilaterate(ctx)
            if res is not None:
                res = type(res)(res.pose, res.method + "-from-guess", res.helper, False)
                trust = TRUST_NONE
        if res is not None:
            self.est.pose = self.refine(res.pose)
            self.init_method = res.method if res.yaw_determined else f"{res.method}-yaw-guess"
            self.trust = trust
            if not self.member:
                self.est.stopped = True     # keeps LTI's placement; observability flags it

    def _place_hint(self, resort: Resort) -> None:
        """A carried node (``resume`` with ``reanchor``): placed at its hint polished against the
        neighbours heard, once a trusted one shares a measurement with it; when LTI would force a
        yaw (nothing helpful heard, e.g. out of range), at its hint as it is."""
        trusted = set(self.nbhd.anchors()) - self.nbhd.rot_untrusted
        linked = any(j in self.nbhd.ranges or j in self.nbhd.my_detections or j in self.nbhd.common_views
                     for j in trusted)
        if not linked and resort < Resort.BEST_YAW:
            return
        assert self.hint is not None
        hint = into_root_frame(self.hint, self.nbhd.root_motion) if self._root_pending else self.hint
        self.est.carried = self.carried_prior(hint)
        self.est.pose = self.refine(hint) if linked else hint
        self.est.stopped = False
        self.hint = None
        if self.layer is None:          # heard nobody: the last period's hop count
            self.layer = self._hint_layer

    def carried_prior(self, pose: Pose) -> PosePrior | None:
        """The carried prediction as a prior on this UAV's own pose for the period
        (``motion.prior_sigma_m``; schemes/online.py), None when off."""
        if self.cfg.carry_prior_t_m <= 0.0:
            return None
        return PosePrior(self.uav, pose, self.cfg.carry_prior_rot_rad, self.cfg.carry_prior_t_m)

    def close(self) -> None:
        """LTI has ended (every Init_cmd that will come has come): a node still waiting takes its
        best yaw; a node LTI forced to guess retries (:meth:`resolve_late`)."""
        if not self.initialised:
            self.try_place(Resort.BEST_YAW)
        elif self.trust != TRUST_FULL and not self.is_root:
            self.resolve_late()

    def resolve_late(self) -> None:
        """Retry a yaw LTI had to guess, now that every Init_cmd that will come has come.

        A node forced to guess (``lti_force``) often had one trusted neighbour at the time; by the
        end of LTI most of its neighbours are placed, and their positions, detections and common
        views may pin its yaw down. Only a yaw the trusted anchors now determine is taken; the
        node then iterates as a trusted one. Unless its Init_cmd already made it a member
        (``announced_member``), its neighbours built their graphs without it (they cannot know
        without another message), so it uses their states and gives none (``late``).
        """
        ctx = self.context()
        order = [j for j in self.nbhd.heard_order if j in ctx.poses]
        res = try_initialise(ctx, order, final=False) if order else None
        if res is None or not res.yaw_determined:
            return
        self.est.pose = self.refine(res.pose)
        self.init_method = f"{self.init_method}>late-{res.method}"
        self.trust = TRUST_FULL
        self.frames.own = None
        self.est.stopped = False
        self.late = not self.announced_member

    def refine(self, pose: Pose) -> Pose:
        """Polish a placement with every edge to the initialised neighbours heard so far.

        The single-edge placement of eq. 10 chains the noise of one edge per hop; a short solve
        of this node alone against all its initialised neighbours (held fixed) uses every range,
        detection and common view it already has, at no extra communication. ``lti_refine=False``
        keeps ``pose`` as it is: the paper's placement. A node with a GNSS fix then takes the fix
        as its position (:meth:`_gnss`).
        """
        return self._gnss(self._polish(pose))

    def _gnss(self, pose: Pose) -> Pose:
        """The GNSS fix as this node's initial position (the paper's use of it), if it has one."""
        fix = self.nbhd.gnss
        return pose if fix is None else Pose(pose.R, np.asarray(fix.t_m, float))

    def _polish(self, pose: Pose) -> Pose:
        if not self.cfg.lti_refine:
            return pose
        nbhd = self.nbhd
        # anchors whose yaw was guessed would pull this placement towards their error
        heard = set(nbhd.heard) - nbhd.rot_untrusted
        ms = nbhd.graph_known.touching(self.uav, heard)
        extra = [e for e in nbhd.common_views.values() if (e.i in heard or e.j in heard)
                 and "common_view" not in nbhd.drop_edges]
        ms = MeasurementSet(ms.ranges, ms.detections, ms.common_views + extra)
        if not (ms.ranges or ms.detections or ms.common_views):
            return pose
        prior = self.est.carried
        cp = compile_problem(Problem(free=(self.uav,), fixed=frozenset(heard), measurements=ms, camera=nbhd.camera,
                                     robust=self.cfg.robust, positions=nbhd.own_positions(self.cfg.gnss_prior),
                                     prior_ids=(self.uav,) if prior is not None else ()))
        states = {j: nbhd.states[j] for j in heard}
        states[self.uav] = pose
        return solve(cp, states, (prior,) if prior is not None else (),
                     LMParams(max_iterations=10, cost_rel_tol=1e-8)).states[self.uav]
