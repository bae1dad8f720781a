"""Scenario files: the typed schema, loading, overrides and one-line validation errors.

A scenario YAML describes one experiment; the defaults below are its documentation.
Loading never raises a traceback at a user: :class:`ScenarioError` carries one line
naming the file, the field and what was expected, and the CLI maps it to exit code 2.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from uavrel.schemes import orders
from uavrel.vision.config import RenderedConfig


class ScenarioError(ValueError):
    """A scenario file or override that cannot be used; the message is one line for the user."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class FormationConfig(_Strict):
    """Initial placement of the UAVs (world frame: x east, y north, z up, ground at z = 0)."""

    kind: Literal["random_box", "grid", "staggered", "line"] = "random_box"
    box_m: tuple[float, float] = Field((400.0, 400.0), description="horizontal extent x, y of the box (m)")
    altitude_m: tuple[float, float] = Field((40.0, 80.0), description="altitude range (m)")
    min_separation_m: float = Field(20.0, ge=0.0)
    spacing_m: float = Field(60.0, gt=0.0, description="grid / staggered / line spacing (m)")
    jitter_m: float = Field(8.0, ge=0.0, description="grid / staggered / line position jitter (m)")
    heading_deg: float = Field(0.0, description="mean yaw, counter-clockwise from +x (deg)")
    heading_spread_deg: float = Field(30.0, ge=0.0, le=180.0, description="yaw uniform in mean ± spread (deg)")
    tilt_spread_deg: float = Field(2.0, ge=0.0, le=30.0, description="roll and pitch uniform in ± spread (deg)")
    require_connected: bool = Field(True, description="resample until UAV 1 reaches every UAV over radio")
    max_attempts: int = Field(200, ge=1)


class MotionConfig(_Strict):
    """Motion between periods. Every period the world moves, every UAV measures again and the swarm
    re-estimates from its last estimate (uavrel/schemes/online.py).

    * ``static``: nobody moves (each period re-measures the same geometry with fresh noise);
    * ``brownian``: a zero-mean Gaussian step of ``sigma_m`` per axis each period (2023 paper,
      section VI-E), and a yaw step of ``yaw_sigma_deg``;
    * ``flight``: the formation flies a path -- its centre moves at ``velocity_mps`` (world frame at
      period 0), the whole formation turning at ``turn_rate_deg_s`` about its centre, so the path is
      an arc --, and each UAV wanders about its slot: per axis a slow sine of amplitude ``sigma_m``
      (yaw: ``yaw_sigma_deg``), its own period of 20-50 s and phase (a UAV's offset is continuous in
      time, not a fresh draw each period).
    """

    model: Literal["static", "brownian", "flight"] = "static"
    sigma_m: float = Field(1.0, ge=0.0, description="brownian: std of the per-period position step; "
                           "flight: amplitude of each UAV's wander about its slot (m, per axis)")
    yaw_sigma_deg: float = Field(0.0, ge=0.0, description="brownian: std of the yaw step; flight: "
                                 "amplitude of the yaw wander (deg)")
    period_s: float = Field(0.1, gt=0.0)
    periods: int = Field(1, ge=1, description="number of estimation periods (the paper's schemes; DGS and "
                         "ASAPP estimate period 0 only)")
    velocity_mps: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="flight: velocity of the "
                                                     "formation centre at period 0 (world frame, m/s)")
    turn_rate_deg_s: float = Field(0.0, description="flight: yaw rate of the whole formation (deg/s, "
                                   "counter-clockwise)")
    predict: Literal["constant_velocity", "hold", "odometry"] = Field(
        "constant_velocity", description="how a UAV already placed predicts its pose in the next period "
        "(UAV 1's body frame): its last two estimates extrapolated, its last estimate held, or its last "
        "estimate moved by its own odometry and UAV 1's (odometry: needs sensors.odometry and carry: reanchor; "
        "UAV 1's displacement reaches it in the Init_cmds it hears)")
    prior_sigma_m: float = Field(0.0, ge=0.0, description="beyond the paper: a carried UAV keeps its prediction as "
                                 "a prior on its own pose (this std per axis, m) in its placement polish and every "
                                 "local solve of the period, so what the last periods' measurements said is not "
                                 "thrown away (a filter's prediction step, without cross-covariances); 0: off, "
                                 "each period is estimated from its own measurements only")
    prior_sigma_deg: float = Field(0.0, ge=0.0, description="... and on its rotation (deg; used when prior_sigma_m > 0)")
    carry: Literal["reanchor", "estimate", "none"] = Field(
        "reanchor", description="a carried UAV places itself in LTI's order at its prediction polished "
        "against the neighbours already placed in the period (reanchor: no yaw search, the same one "
        "Init_cmd; the frame is pinned again from UAV 1 out), or starts the period at its prediction "
        "(estimate: the error drifts, docs/ARCHITECTURE.md 'Online periods'); none: nothing is carried, "
        "every UAV runs LTI from scratch every period (the single-period baseline a carry is measured against)")


class UwbConfig(_Strict):
    enabled: bool = True
    range_m: float = Field(100.0, gt=0.0)
    sigma_m: float = Field(0.1, gt=0.0)
    partners: int = Field(0, ge=0, description="two-way ranging schedule: each UAV polls its this many nearest "
                          "UAVs within range_m (a pair is ranged if either polls the other); 0: every UAV in range")
    dropout: float = Field(0.0, ge=0.0, le=1.0, description="each range is lost with this probability, "
                           "independently per pair and period (seeded; both ends lose it)")


class CameraConfig(_Strict):
    """Front-mounted pinhole camera (paper VI-A: 960x540 at 10 Hz)."""

    width: int = Field(960, ge=16)
    height: int = Field(540, ge=16)
    fx: float = Field(480.0, gt=0.0)
    fy: float = Field(480.0, gt=0.0)
    cx: float | None = Field(None, description="default: width / 2")
    cy: float | None = Field(None, description="default: height / 2")
    rate_hz: float = Field(10.0, gt=0.0)
    pitch_down_deg: float = Field(20.0, ge=-90.0, le=90.0)
    yaw_deg: float = Field(0.0, ge=-180.0, le=180.0)
    t_m: tuple[float, float, float] = Field((0.1, 0.0, 0.0), description="camera position in the body frame (m)")


class ImuConfig(_Strict):
    """The attitude (roll/pitch) an onboard IMU gives: the gravity direction in the body frame."""

    enabled: bool = True
    tilt_sigma_deg: float = Field(0.2, ge=0.0, description="noise of the measured up direction (deg)")


class DetectionConfig(_Strict):
    """Object detection of other UAVs (eq. 2)."""

    enabled: bool = True
    range_m: float = Field(100.0, gt=0.0)
    sigma_px: float = Field(2.0, gt=0.0)
    miss_rate: float = Field(0.05, ge=0.0, le=1.0)
    margin_px: float = Field(5.0, ge=0.0, description="a UAV this close to the image border is not detected")
    min_depth_m: float = Field(1.0, gt=0.0)
    dropout: float = Field(0.0, ge=0.0, le=1.0, description="each detection the detector made is lost with this "
                           "probability, independently per (observer, target, period), on top of miss_rate (seeded)")


class SyntheticConfig(_Strict):
    """Seeded 3-D landmarks with 256-bit descriptors (the synthetic front end)."""

    density_per_m2: float = Field(0.01, gt=0.0, description="landmarks per square metre of ground")
    margin_m: float = Field(300.0, ge=0.0, description="landmark field extends this far beyond the formation box")
    height_m: float = Field(15.0, ge=0.0, description="landmark heights uniform in [0, height_m]")
    max_depth_m: float = Field(250.0, gt=0.0, description="features farther than this are not extracted")
    pixel_sigma_px: float = Field(0.5, ge=0.0)
    bit_flip_prob: float = Field(0.04, ge=0.0, le=0.5)
    outlier_fraction: float = Field(0.2, ge=0.0, le=1.0, description="extra random features per image, as a fraction")


class CommonViewConfig(_Strict):
    """Common-view relative poses from matched features (eq. 3, 6, 7)."""

    enabled: bool = True
    front_end: Literal["synthetic", "rendered"] = "synthetic"
    n_features: int = Field(500, ge=10, description="N_c, features per image")
    min_matches: int = Field(15, ge=5, description="an edge needs at least this many inliers (paper: 15)")
    sigma_rot_deg: float = Field(0.7, gt=0.0, description="relative rotation noise assumed by the factors")
    sigma_dir_deg: float = Field(1.0, gt=0.0, description="translation direction noise assumed by the factors")
    gravity_hint: bool = Field(True, description="verification rejects poses that disagree with the IMUs' up vectors")
    dropout: float = Field(0.0, ge=0.0, le=1.0, description="each verified common-view edge is lost with this "
                           "probability, independently per pair and period (seeded; every UAV holding the pair "
                           "loses it)")
    # --- what of its features a UAV sends in Init_cmd (uavrel/sensors/sendpolicy.py). The defaults
    # send every feature as extracted in format F2: every lossy option measured (tools/bench_vision.py,
    # docs/VISION.md) cost edge quality or the final estimate on paper-100 somewhere, and the lossless
    # F3 coders save 0.5%, so a smaller Init_cmd is a choice a scenario makes (e.g. descriptor_bits 128,
    # keypoint_step_px 0.25, feature_coder lzma: 1.9x smaller)
    feature_budget: int = Field(0, ge=0, description="send only the strongest this many of the n_features (by detector "
                                "response); 0: all (a budget on both sides of a pair keeps ~budget² of its "
                                "correspondences: it costs direction accuracy first)")
    descriptor_bits: int = Field(256, ge=8, le=256, multiple_of=8,
                                 description="send this many of the 256 ORB tests of each descriptor (128: the "
                                 "matching of 256 at half the bytes; 64 loses ~10% of the edges)")
    descriptor_bit_order: Literal["pattern", "learned"] = Field(
        "pattern", description="which tests descriptor_bits keeps: the first of OpenCV's pattern, or of the order "
        "learned for matching (uavrel/vision/bitorder.py; measured no better on the bench pairs)")
    keypoint_step_px: Literal[0.125, 0.25, 0.5, 1.0] = Field(0.125, description="keypoints sent on this grid (px)")
    feature_coder: Literal["f2", "zlib", "lzma"] = Field(
        "f2", description="wire encoding of the features: f2 (32-byte descriptors, 1/8 px keypoints only) or format "
        "F3 with its keypoint block compressed by zlib or lzma (uavrel/vision/codec.py; all lossless, "
        "lzma 0.5% smaller than f2 on the bench pairs)")
    synthetic: SyntheticConfig = SyntheticConfig()
    rendered: RenderedConfig = RenderedConfig()

    @model_validator(mode="after")
    def _coder_fits(self) -> "CommonViewConfig":
        if self.feature_coder == "f2" and (self.descriptor_bits != 256 or self.keypoint_step_px != 0.125):
            raise ValueError("feature_coder f2 sends 256-bit descriptors and 1/8 px keypoints only; "
                             "use zlib or lzma with descriptor_bits or keypoint_step_px")
        return self


class GnssConfig(_Strict):
    """GNSS fixes on some UAVs (section VI-F): the true position plus zero-mean Gaussian noise.

    Which UAVs: the first ``n_uavs`` of a seeded permutation of UAVs 2..N (UAV 1's body frame is
    the estimation frame, so its pose is the identity by definition); the sets are nested, so
    n_uavs = k + 1 adds one UAV to the k of n_uavs = k. A fix is expressed in UAV 1's body frame
    of the period, as the paper's simulation gives it (a real swarm would convert the GNSS fix
    with UAV 1's own fix and heading; that conversion is taken as exact here).
    """

    n_uavs: int = Field(0, ge=0, description="how many UAVs have a GNSS fix (0: none)")
    sigma_m: float = Field(0.1 ** 0.5, gt=0.0, description="noise std per axis (m); the paper: variance 0.1")
    prior: bool = Field(False, description="false: the fix is the UAV's initial position only (the paper); "
                        "true: also a position prior (sigma_m) in its own local graph and in the centralized "
                        "problem, beyond the paper")


class OdometryConfig(_Strict):
    """Own-motion odometry (VIO / IMU preintegration, uavrel/sensors/odometry.py): each UAV's own
    displacement between consecutive periods, in its body frame, with Gaussian noise. Off by
    default: the paper's sensors give none, and a UAV then predicts from its estimates alone
    (``motion.predict``)."""

    enabled: bool = False
    sigma_m: float = Field(0.05, ge=0.0, description="noise std of the displacement per axis per period (m)")
    sigma_deg: float = Field(0.1, ge=0.0, description="noise std of the rotation per axis per period (deg)")


class SensorsConfig(_Strict):
    uwb: UwbConfig = UwbConfig()
    imu: ImuConfig = ImuConfig()
    camera: CameraConfig = CameraConfig()
    detection: DetectionConfig = DetectionConfig()
    common_view: CommonViewConfig = CommonViewConfig()
    gnss: GnssConfig = GnssConfig()
    odometry: OdometryConfig = OdometryConfig()


class NetworkConfig(_Strict):
    """Radio link emulation (unit-disk graph, loss, latency, air time) and TDMA."""

    comm_range_m: float = Field(100.0, gt=0.0, description="unit-disk radius; paper: not less than the UWB range")
    loss: float = Field(0.0, ge=0.0, lt=1.0, description="independent packet loss probability")
    latency_ms: float = Field(1.0, ge=0.0)
    bitrate_bps: float = Field(2.0e6, gt=0.0)
    guard_ms: float = Field(0.2, ge=0.0, description="guard time per TDMA slot")
    idle_slots: Literal["hold", "release"] = Field(
        "hold", description="a TDMA slot none of whose owners transmits (event-triggered sending, "
        "estimation.send_threshold_m, held its StateRefresh_cmd back): hold -- it stays idle for its full "
        "length, as a fixed schedule has it and the paper's time model charges every slot; release -- beyond "
        "the paper, it ends after one guard time (its listeners sense the empty channel and the next slot's "
        "owner starts: carrier-sensed TDMA), so a phase costs its busy slots plus one guard per idle one")


class EstimationConfig(_Strict):
    scheme: str = Field("ripple", description="centralized, or a registered iteration order: "
                        "ripple | parallel | sequential (uavrel/schemes/orders.py)")
    model: Literal["pbm", "nbm"] = "pbm"
    max_rounds: int = Field(60, ge=1, description="per-node iteration limit")
    stop_rel_tol: float = Field(1e-3, gt=0.0, description="a node stops when |dF| <= stop_rel_tol F + stop_abs_tol")
    stop_abs_tol: float = Field(1e-8, ge=0.0, description="... of its local objective F (cost units: half chi-square)")
    min_rounds: int = Field(2, ge=1, description="no node stops before this many iterations")
    stop_patience: int = Field(1, ge=1, description="a node stops after this many consecutive settled rounds "
                               "(1: the paper's rule; 2 ignores a single small change of an oscillating node)")
    prior_sigma_scale: float = Field(10.0, gt=0.0, description="PBM priors on neighbours: this many sensor sigmas")
    pbm_gauge: Literal["align", "priors"] = Field(
        "align", description="root-less PBM patch: undo its rigid motion (align) or trust the priors alone")
    local_lm_iterations: int = Field(3, ge=1, description="LM iterations per local solve (warm-started)")
    local_cost_rel_tol: float = Field(1e-6, gt=0.0, description="a local solve stops below this relative gain")
    lti_frames: bool = Field(False, description="beyond the paper: a UAV whose yaw nothing pins roots a frame "
                             "that its descendants join and the first with an independent link fixes "
                             "(schemes/frames.py); off: it is a guess")
    lti_refine: bool = Field(True, description="polish each LTI placement with every edge to the neighbours "
                                               "heard (no extra traffic); false: the paper's eq. 10 placement")
    drop_edges: tuple[Literal["distance", "detection", "common_view"], ...] = Field(
        (), description="edge types left out of every factor graph (local graphs, LTI's polish, the centralized "
        "problem) while the sensors still measure them: LTI still places from them and a common view keeps its "
        "UWB scale (eq. 7); Table III's 'edge absent' reading. A sensor's enabled: false removes the measurement")
    members: Literal["full", "position"] = Field(
        "position", description="who iterates: UAVs LTI placed with a pinned yaw (full), or also those with a "
                                "pinned position and an ambiguous yaw (position; the centralized problem holds them)")
    robust: Literal["none", "huber", "cauchy"] = Field(
        "huber", description="robust loss on every factor (LTI guesses and stray edges cannot drag the rest)")
    # beyond the paper (uavrel/schemes/variants.py); the defaults are the paper's schemes
    coarse: bool = Field(False, description="two-level correction: once per round a coarse step, a rigid "
                                            "correction per cell (convergecast + broadcast over the BFS tree)")
    coarse_cell_m: float = Field(0.0, ge=0.0, description="coarse cells: squares of this size (m) in UAV 1's "
                                                           "horizontal plane; 0: one cell, the whole formation")
    coarse_shift: bool = Field(False, description="coarse cells: alternate cycles on a grid staggered by half "
                                                  "a cell (a soft cluster cut by one grid lies in a cell of the other)")
    coarse_history: int = Field(0, ge=0, le=6, description="coarse step: also weight each UAV's last this many "
                                                            "round increments (acceleration across rounds; 0: off)")
    stop: Literal["local", "global"] = Field(
        "local", description="local: each node's own rule (paper); global: the root stops the run when the "
                             "global cost stops improving (rides the same convergecast)")
    global_stop_tol: float = Field(1e-4, gt=0.0, description="global rule: relative cost decrease per round")
    global_stop_patience: int = Field(2, ge=1, description="global rule: rounds in a row below the tolerance")
    relax: float = Field(1.0, gt=0.0, lt=2.0, description="over-relaxation of each node's local step (1: off)")
    momentum: float = Field(0.0, ge=0.0, lt=1.0, description="heavy-ball weight of the previous local step (0: off)")
    polish: bool = Field(False, description="PBM: finish each local step with an NBM solve of the own pose "
                                            "(NBM's fixed point, the centralized optimum; no extra packets)")
    # online periods (motion.periods > 1; uavrel/schemes/online.py): off by default, the paper's rule per period
    warm_stop: bool = Field(False, description="a UAV carried into a period (warm start) may stop after its first "
                            "round: that solve is judged against the objective at its carried start, min_rounds does not "
                            "apply to it, and with event-triggered sending (send_threshold_m) a round that moved it "
                            "less than the threshold also counts as settled (it would send nothing, and its next "
                            "solve against unchanged neighbours would repeat this one). Off: every period starts "
                            "the paper's rule afresh, so a warm start can never stop before min_rounds rounds")
    send_threshold_m: float = Field(0.0, ge=0.0, description="event-triggered sending: a UAV whose state moved less "
                                    "than this (m) and send_threshold_deg since the state it last sent (its "
                                    "Init_cmd's or StateRefresh_cmd's) sends no StateRefresh_cmd; neighbours keep "
                                    "that last state. 0 (and 0 deg): every iteration sends, as in the paper")
    send_threshold_deg: float = Field(0.0, ge=0.0, description="... and its rotation less than this (deg)")
    # the Table II baselines, schemes dgs and asapp (BASELINES.md sections 1, 2 and 8; schemes/baseline_node.py)
    dgs_eta_r: float = Field(0.1, ge=0.0, description="DGS: rotation stage ends when every change is below this")
    dgs_eta_p: float = Field(0.1, ge=0.0, description="DGS: pose passes end when every change is below this")
    dgs_max_sweeps: int = Field(1000, ge=1, description="DGS: sweeps per stage at most")
    dgs_gamma: float = Field(1.0, gt=0.0, lt=2.0, description="DGS: relaxation (1: Gauss-Seidel; SOR otherwise)")
    dgs_weights: Literal["unit", "information"] = Field(
        "unit", description="DGS pose edges: unit weights (reference code) or the sensors' information")
    dgs_range_passes: int = Field(2, ge=1, le=5, description="DGS (range-extended): pose passes, the first with "
                                  "ranges linearised at LTI's positions, each later at the previous pass's")
    asapp_step: float = Field(5e-4, gt=0.0, description="ASAPP: gradient step gamma (JSAC 2023: 5e-4)")
    asapp_step_rule: Literal["fixed", "lipschitz"] = Field(
        "fixed", description="ASAPP: every UAV steps asapp_step (paper), or min(asapp_step, 1 / its block's "
                             "Lipschitz bound) (BASELINES.md 2.3's safe rule; beyond the paper)")
    asapp_rate_hz: float = Field(1000.0, gt=0.0, description="ASAPP: Poisson clock rate lambda (JSAC 2023: 1000)")
    asapp_window_ms: float = Field(10.0, gt=0.0, description="ASAPP: clock window per iteration phase (ms)")
    asapp_duration_s: float = Field(1.0, gt=0.0, description="ASAPP: clock time after the initialisation (s)")
    asapp_init_sweeps: int = Field(50, ge=1, description="ASAPP: DGS initialisation, sweeps per stage at most")

    @field_validator("scheme")
    @classmethod
    def _known_scheme(cls, v: str) -> str:
        known = ("centralized", *orders.names())
        if v not in known:
            raise ValueError(f"unknown scheme {v!r}; expected one of {', '.join(known)}")
        return v


class TrackerConfig(_Strict):
    """An optional range-only formation tracker process in the swarm (2018 paper's WCKF)."""

    enabled: bool = Field(False, description="swarm up also starts agents/tracker.py on the run's radio plane")
    sigma_a_mps2: float = Field(4.0, gt=0.0, description="WCKF process noise (acceleration, per axis)")


class TimeConfig(_Strict):
    compute: Literal["modelled", "measured"] = Field(
        "modelled", description="what a node step is charged: the modelled cost of its counted operations "
        "(deterministic; uavrel/workmeter.py) or its measured CPU time")
    compute_scale: float = Field(1.0, gt=0.0, description="multiplies the charged compute time (slower onboard computers)")
    accounting: Literal["physical", "paper"] = Field(
        "physical", description="which clock gives the headline virtual times: 'physical' (a phase costs "
        "its two-hop TDMA colouring's slots; stopped nodes are skipped) or 'paper' (section V-C: d + Δ·s "
        "per parallel phase, d + Δ_L·s per RIPPLE phase, N·(d + s) per sequential round with every node "
        "charged; uavrel/schemes/paper_time.py); every summary records both")


class Scenario(_Strict):
    """One experiment: swarm, sensors, network, estimation."""

    name: str = "unnamed"
    description: str = ""
    seed: int = Field(1, ge=0)
    n_uavs: int = Field(10, ge=2, le=1000)
    formation: FormationConfig = FormationConfig()
    motion: MotionConfig = MotionConfig()
    sensors: SensorsConfig = SensorsConfig()
    network: NetworkConfig = NetworkConfig()
    estimation: EstimationConfig = EstimationConfig()
    time: TimeConfig = TimeConfig()
    tracker: TrackerConfig = TrackerConfig()

    @model_validator(mode="after")
    def _check(self) -> "Scenario":
        if self.network.comm_range_m < self.sensors.uwb.range_m:
            raise ValueError("network.comm_range_m must be >= sensors.uwb.range_m (paper section III-A)")
        g = self.sensors.gnss
        if g.n_uavs > self.n_uavs - 1:
            raise ValueError(f"sensors.gnss.n_uavs must be at most n_uavs - 1 = {self.n_uavs - 1} (UAVs 2..N; "
                             f"UAV 1 defines the frame), got {g.n_uavs}")
        if self.motion.predict == "odometry" and not self.sensors.odometry.enabled:
            raise ValueError("motion.predict: odometry needs sensors.odometry.enabled: true")
        if self.motion.predict == "odometry" and self.motion.carry != "reanchor":
            raise ValueError("motion.predict: odometry needs motion.carry: reanchor (UAV 1's displacement "
                             "arrives with the Init_cmds of the period)")
        if self.motion.prior_sigma_m > 0 and self.motion.prior_sigma_deg <= 0:
            raise ValueError("motion.prior_sigma_deg must be > 0 when motion.prior_sigma_m is")
        if g.prior and g.n_uavs and self.estimation.scheme in ("dgs", "asapp"):
            raise ValueError(f"sensors.gnss.prior: the {self.estimation.scheme} baseline has no local graph to "
                             "put a prior in; use prior: false (GNSS as initial values)")
        return self


def _format_error(source: str, exc: ValidationError, raw: dict, blame: dict[str, str] | None = None) -> str:
    """One line for the first error; ``blame``: dotted key -> what the user typed to set it (a
    ``--set``), named instead of the file when the error is in that field."""
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"])
    for key, label in (blame or {}).items():
        # the field itself, inside it, or (an unknown name) the section the override created
        if loc == key or loc.startswith(key + ".") or (err["type"] == "extra_forbidden" and key.startswith(loc + ".")):
            source = label
            break
    if err["type"] == "extra_forbidden":
        parent = _model_at(Scenario, [str(p) for p in err["loc"][:-1]])
        hint = ""
        if parent is not None:
            close = difflib.get_close_matches(str(err["loc"][-1]), list(parent.model_fields), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
        return f"{source}: unknown field '{loc}'{hint}"
    if not loc:
        return f"{source}: {err['msg'].removeprefix('Value error, ')}"
    return f"{source}: field '{loc}': {err['msg'].removeprefix('Value error, ')} (got {err.get('input')!r})"


def _model_at(model: type[BaseModel], path: list[str]) -> type[BaseModel] | None:
    for key in path:
        field = model.model_fields.get(key)
        if field is None or not isinstance(field.annotation, type) or not issubclass(field.annotation, BaseModel):
            return None
        model = field.annotation
    return model


def apply_override(raw: dict, assignment: str) -> None:
    """Apply one ``a.b.c=value`` override (value parsed as YAML) to a raw scenario dict."""
    if "=" not in assignment:
        raise ScenarioError(f"--set {assignment!r}: expected KEY=VALUE, e.g. sensors.uwb.sigma_m=0.2")
    key, value = assignment.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise ScenarioError(f"--set {assignment!r}: empty key")
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError:
        parsed = value
    node = raw
    for p in parts[:-1]:
        child = node.get(p)
        if child is None:
            child = node[p] = {}
        if not isinstance(child, dict):
            raise ScenarioError(f"--set {assignment!r}: '{p}' is not a section")
        node = child
    node[parts[-1]] = parsed


def parse_scenario(raw: Any, source: str = "<scenario>", overrides: list[str] | tuple[str, ...] = (),
                   labels: dict[str, str] | None = None) -> Scenario:
    """Validate a raw mapping (plus overrides) into a :class:`Scenario`. An error in a field an
    override set names the override (``labels[assignment]``, default ``--set KEY=VALUE``), not
    the file."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: expected a mapping at the top level, got {type(raw).__name__}")
    raw = _deep_copy(raw)
    blame: dict[str, str] = {}
    for ov in overrides:
        apply_override(raw, ov)
        key = ".".join(p for p in ov.split("=", 1)[0].strip().split(".") if p)
        blame[key] = (labels or {}).get(ov, f"--set {ov}")
    try:
        return Scenario.model_validate(raw)
    except ValidationError as exc:
        raise ScenarioError(_format_error(source, exc, raw, blame)) from None


def load_scenario(path: str | Path, overrides: list[str] | tuple[str, ...] = (),
                  labels: dict[str, str] | None = None) -> Scenario:
    """Read, validate and resolve a scenario file (``labels``: see :func:`parse_scenario`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a scenario file") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a text file (a scenario is YAML in UTF-8)") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenarioError(f"{path}: not valid YAML{where}") from None
    return parse_scenario(raw, str(path), overrides, labels)


def scenario_to_yaml(s: Scenario) -> str:
    """The resolved scenario (defaults filled in) as YAML."""
    return yaml.safe_dump(s.model_dump(mode="json"), sort_keys=False)


def _deep_copy(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _deep_copy(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_deep_copy(v) for v in d]
    return d
