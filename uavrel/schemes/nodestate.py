"""What the parts of one UAV's estimator share: its settings, its estimate, its neighbourhood.

A node (:class:`~uavrel.schemes.node.Node`) is LTI placement
(:mod:`uavrel.schemes.placement`, with the frames of :mod:`uavrel.schemes.frames`), the local
iterator (:mod:`uavrel.schemes.iterator`) and, in some variants, the sync cycle
(:mod:`uavrel.schemes.sync`). They work on the same two pieces of state, kept here:

* :class:`Estimate` -- this UAV's pose and whether it has stopped. LTI writes it while it places
  the node; after LTI the local iterator and the sync cycle's coarse steps move it.
* :class:`Neighbourhood` -- what this UAV knows of the others: its own measurements, what its
  neighbours' Init_cmds carried (their poses, ranges, detections, features), the common views it
  verified, and the neighbours' latest broadcast states.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from uavrel.camera import Camera
from uavrel.graph.localgraph import Model
from uavrel.graph.measurements import CommonView, Detection, MeasurementSet, PosePrior, PositionPrior, Range
from uavrel.graph.solver import LMParams
from uavrel.lie import Pose
from uavrel.schemes.messages import TRUST_FULL, TRUST_POSITION, InitCmd, StateRefresh
from uavrel.sensors.frontend import Features

#: (i, feat_i, j, feat_j, d_ij) -> the verified common-view edge or None.
CommonViewFn = Callable[[int, Features | None, int, Features | None, float | None], CommonView | None]


@dataclass(frozen=True)
class NodeConfig:
    """One node's settings (built from the scenario by :func:`uavrel.schemes.assembly.node_config`)."""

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
    pbm_gauge: str = "align"          # "align" | "priors" (see iterator.realign)
    detection_range_m: float = 0.0    # for LTI's negative evidence (0: off)
    miss_penalty: float = 6.0
    # beyond the paper (uavrel/schemes/variants.py): all off by default
    coarse: bool = False              # two-level correction once per round (schemes/coarse.py)
    coarse_cell_m: float = 0.0        # ... its cells (m); 0: one cell, the formation as a whole
    coarse_shift: bool = False        # ... alternate cycles on a grid staggered by half a cell
    coarse_history: int = 0           # ... plus weights on each UAV's last rounds' increments (0: off; <= 6)
    global_stop: bool = False         # the root's rule on the global cost replaces the per-node rule
    global_stop_tol: float = 1e-4     # relative decrease of the global cost per round
    global_stop_patience: int = 2     # ... below the tolerance this many rounds in a row
    relax: float = 1.0                # over-relaxation of the local step (1: the paper's step)
    momentum: float = 0.0             # heavy-ball weight of the previous local step (0: off)
    polish: bool = False              # PBM: finish each step with an NBM solve of the own pose (iterator.py)
    warm_stop: bool = False           # a warm-started (carried) node may stop after its first round (iterator.py)
    send_threshold_m: float = 0.0     # event-triggered sending: no StateRefresh_cmd below this move (0: always send)
    send_threshold_rad: float = 0.0   # ... and this rotation
    carry_prior_t_m: float = 0.0      # a carried node's prediction as a prior on its own pose (0: off; online.py)
    carry_prior_rot_rad: float = 0.0  # ... its rotation sigma
    lti_refine: bool = True           # polish each LTI placement with all edges heard (Placement.refine)
    lti_frames: bool = False          # place forced UAVs' descendants in a frame LTI can fix later (frames.py)
    members: str = "position"         # who iterates: "full" (pinned yaw only) | "position" (also pinned position)
    gnss_prior: bool = False          # a node's own GNSS fix is also a position prior in its graphs (not only its init)
    drop_edges: tuple[str, ...] = ()  # edge types left out of every factor graph (estimation.drop_edges)
    # the Table II baselines (uavrel/schemes/baseline_node.py; BASELINES.md section 8 defaults)
    baseline: str | None = None       # "dgs" | "asapp": the iterations are the baseline's, not a local solve
    seed: int = 0                     # ASAPP's Poisson clocks
    dgs_stages: int = 3               # DGS stages: rotations, then 1 + range re-linearisations pose passes
    dgs_eta_r: float = 0.1
    dgs_eta_p: float = 0.1
    dgs_gamma: float = 1.0
    dgs_weights: str = "unit"         # "unit" | "information" (pose edges; bearings and ranges always 1/sigma^2)
    asapp_step: float = 5e-4
    asapp_step_rule: str = "fixed"    # "fixed" | "lipschitz": min(asapp_step, 1 / the block's Lipschitz bound)
    asapp_rate_hz: float = 1000.0
    asapp_window_ms: float = 10.0

    @property
    def sync(self) -> bool:
        """A once-per-round convergecast runs (for the coarse step and/or the global stop rule)."""
        return self.coarse or self.global_stop


def member_trust(trust: int | None, members: str) -> bool:
    """A UAV placed with this trust iterates and enters its neighbours' graphs (``NodeConfig.members``)."""
    return trust == TRUST_FULL or (trust == TRUST_POSITION and members == "position")


@dataclass
class Estimate:
    """This UAV's current pose (None until LTI places it) and whether it has stopped (no longer
    computes or sends)."""

    pose: Pose | None
    stopped: bool
    # online periods: the carried prediction as a prior on this pose for the period (motion.prior_sigma_m)
    carried: PosePrior | None = None


class Neighbourhood:
    """What one UAV knows of the others, and its own measurements.

    ``gnss`` is this UAV's own GNSS fix, if it has one (never sent: a neighbour's local graph
    does not hold it). ``known`` holds every measurement this UAV has (its own, those its neighbours' Init_cmds
    carried, and the common views verified so far), each once. ``heard`` holds the Init_cmds of
    the neighbours it builds on, in ``heard_order``; ``states`` their latest broadcast poses.
    Init_cmds of LTI's guesses (and of frame members whose frame is not yet fixed) are kept
    apart in ``guesses``: counted as heard, never built upon.
    """

    def __init__(self, uav: int, ranges: list[Range], detections: list[Detection], features: Features | None,
                 camera: Camera, cv_fn: CommonViewFn, members: str = "position",
                 gnss: PositionPrior | None = None, drop_edges: tuple[str, ...] = ()) -> None:
        self.uav = uav
        self.drop_edges = drop_edges   # measured and used by LTI, never a factor (estimation.drop_edges)
        self.gnss = gnss            # this UAV's own GNSS fix (sensors.gnss), if it has one
        self.camera = camera
        self.features = features
        self.cv_fn = cv_fn
        self.members = members
        self.ranges: dict[int, Range] = {(r.j if r.i == uav else r.i): r for r in ranges}
        self.my_detections: dict[int, Detection] = {d.j: d for d in detections}
        self.known = MeasurementSet(list(ranges), list(detections), [])
        self._known_keys: set[tuple] = {("r", r.i, r.j) for r in ranges} | {("d", d.i, d.j) for d in detections}
        self.heard: dict[int, InitCmd] = {}
        self.heard_order: list[int] = []
        self.states: dict[int, Pose] = {}
        self.common_views: dict[int, CommonView] = {}
        self.rot_untrusted: set[int] = set()   # heard neighbours whose yaw LTI could not pin down
        self.guesses: dict[int, InitCmd] = {}
        # UAV 1's own displacement since the last period (sensors.odometry): UAV 1's from its
        # odometry, anyone else's from the first Init_cmd heard that carries it (relayed in its own)
        self.root_motion: Pose | None = None

    # ------------------------------------------------------------ measurements
    def add(self, m: Range | Detection | CommonView) -> None:
        """Add a measurement to ``known`` unless it is there already."""
        if isinstance(m, Range):
            key, lst = ("r", m.i, m.j), self.known.ranges
        elif isinstance(m, Detection):
            key, lst = ("d", m.i, m.j), self.known.detections
        else:
            key, lst = ("c", m.i, m.j), self.known.common_views
        if key not in self._known_keys:
            self._known_keys.add(key)
            lst.append(m)

    def range_between(self, a: int, b: int) -> float | None:
        """The known range between UAVs a and b (m), if any."""
        lo, hi = min(a, b), max(a, b)
        for r in self.known.ranges:
            if r.i == lo and r.j == hi:
                return r.d_m
        return None

    def verify_view(self, j: int, features: Features | None) -> CommonView | None:
        """This UAV's common view with UAV j (matching and verification of the two feature sets)."""
        return self.cv_fn(self.uav, self.features, j, features, self.range_between(self.uav, j))

    @property
    def graph_known(self) -> MeasurementSet:
        """``known`` as factors: without the edge types the scenario leaves out of the graphs."""
        return self.known.without(self.drop_edges)

    def own_positions(self, prior: bool) -> tuple[PositionPrior, ...]:
        """The position priors this UAV's own problems carry: its GNSS fix when ``prior``."""
        return (self.gnss,) if prior and self.gnss is not None else ()

    # ------------------------------------------------------------ neighbours
    def knows(self, j: int) -> bool:
        """An Init_cmd of UAV j has been heard (built upon or kept apart) or j is this UAV."""
        return j in self.heard or j == self.uav or j in self.guesses

    def hear(self, msg: InitCmd) -> None:
        """Build upon a placed neighbour's Init_cmd: its pose as its state, its measurements as known."""
        j = msg.src
        if msg.trust == TRUST_POSITION:
            self.rot_untrusted.add(j)
        self.heard[j] = msg
        self.heard_order.append(j)
        self.states[j] = msg.pose
        for r in msg.ranges:
            self.add(r)
        for d in msg.detections:
            self.add(d)

    def refresh(self, msg: StateRefresh) -> None:
        """A heard neighbour's new state (StateRefresh_cmd of a UAV not heard: ignored)."""
        if msg.src in self.states:
            self.states[msg.src] = msg.pose

    def is_member(self, j: int) -> bool:
        """Neighbour j iterates, as its Init_cmd told (a guess is never in ``heard``)."""
        return j in self.heard and member_trust(self.heard[j].trust, self.members)

    def members_heard(self) -> set[int]:
        """The heard neighbours that iterate."""
        return {j for j in self.heard if self.is_member(j)}

    def anchors(self) -> dict[int, Pose]:
        """The heard neighbours' states, LTI's guesses left out."""
        return {j: p for j, p in self.states.items() if j not in self.guesses}

    def announced_layers(self) -> Mapping[int, int]:
        """The layer every Init_cmd heard announced, guesses included (the BFS tree of LTI)."""
        return {j: m.layer for j, m in {**self.guesses, **self.heard}.items()}
