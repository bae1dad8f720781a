"""All sensors of the swarm for one scenario: what each UAV measures in a period.

:class:`SensorSuite` is what both executors use: a UAV agent asks only for its own
measurements (:meth:`own`); the reference executor and the centralized baseline also ask
for the whole set (:meth:`all_measurements`). Common-view edges are computed from the
two feature sets alone, so any node holding both computes the same edge (cached here;
the modelled compute clock charges the asking node for every reuse, uavrel/workmeter.py).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from uavrel import workmeter
from uavrel.camera import Camera, mounting
from uavrel.lie import Pose, so3_exp
from uavrel.rng import rng_for, uniform_for
from uavrel.graph.measurements import CommonView, Detection, MeasurementSet, Range
from uavrel.scenario import Scenario
from uavrel.sensors.commonview import common_view_edge
from uavrel.sensors.detection import detections_of
from uavrel.sensors.frontend import Features, FrontEnd
from uavrel.sensors.gnss import GnssFix, gnss_fix, gnss_uavs
from uavrel.sensors.odometry import odometry
from uavrel.sensors.sendpolicy import features_to_send
from uavrel.sensors.synthetic import SyntheticFrontEnd
from uavrel.sensors.uwb import ranges_of
from uavrel.world.truth import World


def camera_of(scenario: Scenario) -> Camera:
    c = scenario.sensors.camera
    return Camera(
        c.fx, c.fy, c.cx if c.cx is not None else c.width / 2.0, c.cy if c.cy is not None else c.height / 2.0,
        c.width, c.height, mounting(c.pitch_down_deg, c.yaw_deg, c.t_m),
    )


def measured_up(s: Scenario, T_wb: Pose, period: int, uav: int) -> np.ndarray:
    """The IMU's up direction in the body frame (world z seen from the body), with seeded tilt noise."""
    up = T_wb.R.T @ np.array([0.0, 0.0, 1.0])
    sigma = np.radians(s.sensors.imu.tilt_sigma_deg)
    if sigma > 0:
        up = so3_exp(rng_for(s.seed, "imu", period, uav).normal(0.0, sigma, 3)) @ up
    return (up / np.linalg.norm(up)).astype(np.float32)


@dataclass(frozen=True)
class OwnMeasurements:
    """What UAV ``uav`` measures itself: its ranges, its detections, its features, on a UAV
    with GNSS (``sensors.gnss``) its fix, and with ``sensors.odometry`` after the first period its
    own displacement since the last one."""

    uav: int
    ranges: list[Range]
    detections: list[Detection]
    features: Features | None
    gnss: GnssFix | None = None
    odometry: Pose | None = None     # its own displacement since the last period (sensors.odometry)


def make_front_end(scenario: Scenario, camera: Camera, world: World) -> FrontEnd:
    cv = scenario.sensors.common_view
    if cv.front_end == "rendered":
        from uavrel.vision.rendered import RenderedFrontEnd  # heavy; only when asked for

        return RenderedFrontEnd(camera, cv.rendered, scenario.seed, n_features=cv.n_features)
    p = world.positions(0)
    return SyntheticFrontEnd(scenario, camera, (p[:, 0].min(), p[:, 0].max(), p[:, 1].min(), p[:, 1].max()))


class SensorSuite:
    """Seeded sensors over a :class:`World`."""

    def __init__(self, scenario: Scenario, world: World | None = None) -> None:
        self.scenario = scenario
        self.world = world or World(scenario)
        self.camera = camera_of(scenario)
        self._front_end: FrontEnd | None = None
        # edge and the operations computing it took (charged again on every reuse, uavrel/workmeter.py)
        self._cv_cache: dict[tuple[int, int, int], tuple[CommonView | None, dict[str, float]]] = {}
        self._own_cache: dict[tuple[int, int], OwnMeasurements] = {}

    def shared(self, edges: bool = False, own: bool = False) -> "SensorSuite":
        """A suite over this one's world and front end (the scene with the ground tiles painted so
        far, or the landmark field: what every UAV computes identically and only reads). With
        ``edges`` it also reads the common-view edges computed so far, as every node of one process
        does (an edge is a function of the two feature sets alone, and :meth:`common_view` answers
        only a caller that passes both; the modelled clock charges each reuse). With ``own`` it
        also reads the measurements made so far (:meth:`own`: a function of the seeded world and the
        UAV alone, so a UAV reading its own gets what it would measure), as ``uavrel sim``'s agents
        read the reference's; without it, whoever holds the suite measures for itself. A swarm's
        zygote (uavrel/runtime/zygote.py) builds these parts once and its forked agents share the
        pages."""
        out = SensorSuite(self.scenario, self.world)
        out._front_end = self.front_end
        if edges:
            out._cv_cache = self._cv_cache
        if own:
            out._own_cache = self._own_cache
        return out

    @property
    def front_end(self) -> FrontEnd:
        if self._front_end is None:
            self._front_end = make_front_end(self.scenario, self.camera, self.world)
        return self._front_end

    def own(self, uav: int, period: int = 0) -> OwnMeasurements:
        """What ``uav`` measures in ``period`` (cached: a rendered image costs tens of ms, and
        ``uavrel sim --compare`` runs every configuration on the same measurements)."""
        key = (uav, period)
        if key not in self._own_cache:
            self._own_cache[key] = self._measure(uav, period)
        return self._own_cache[key]

    def _measure(self, uav: int, period: int) -> OwnMeasurements:
        s = self.scenario
        poses = self.world.poses(period)
        positions = {i: T.t for i, T in poses.items()}
        ranges = ranges_of(s.sensors.uwb, s.seed, period, uav, positions)
        dets = detections_of(s.sensors.detection, self.camera, s.seed, period, uav, poses)
        feats = self.front_end.features(uav, poses[uav], period) if s.sensors.common_view.enabled else None
        if feats is not None:
            feats = features_to_send(feats, s.sensors.common_view)  # what it sends is what it matches
        if feats is not None and s.sensors.imu.enabled:
            feats = dataclasses.replace(feats, up_body=measured_up(s, poses[uav], period, uav))
        return OwnMeasurements(uav, ranges, dets, feats, self.gnss(uav, period), self.odometry(uav, period))

    def odometry(self, uav: int, period: int) -> Pose | None:
        """``uav``'s measured displacement from period - 1 to ``period`` (uavrel/sensors/odometry.py);
        None without ``sensors.odometry`` and in period 0."""
        cfg = self.scenario.sensors.odometry
        if not cfg.enabled or period < 1:
            return None
        return odometry(cfg, self.scenario.seed, period, uav, self.world.poses(period - 1)[uav],
                        self.world.poses(period)[uav])

    @property
    def gnss_uavs(self) -> tuple[int, ...]:
        """The UAVs with a GNSS fix (uavrel/sensors/gnss.py states the rule)."""
        return gnss_uavs(self.scenario.sensors.gnss, self.scenario.seed, self.scenario.n_uavs)

    def gnss(self, uav: int, period: int = 0) -> GnssFix | None:
        """``uav``'s GNSS fix in UAV 1's body frame of ``period``, None if it has no GNSS."""
        if uav not in self.gnss_uavs:
            return None
        t = self.world.poses_uav1(period)[uav].t
        return gnss_fix(self.scenario.sensors.gnss, self.scenario.seed, period, uav, t)

    def common_view(
        self, i: int, feat_i: Features | None, j: int, feat_j: Features | None, d_m: float | None, period: int = 0
    ) -> CommonView | None:
        """The edge between i and j (canonical order i < j), from their features and range."""
        if feat_i is None or feat_j is None or d_m is None:
            return None
        if i > j:
            i, j, feat_i, feat_j = j, i, feat_j, feat_i
        cfg = self.scenario.sensors.common_view
        if cfg.dropout > 0.0 and uniform_for(self.scenario.seed, "cv_dropout", period, i, j) < cfg.dropout:
            return None       # the pair's edge is lost for every UAV that asks (keyed by the pair)
        key = (period, i, j)
        if key in self._cv_cache:
            edge, ops = self._cv_cache[key]
            workmeter.recharge(ops)      # the asking node computes it itself (modelled clock)
            return edge
        before = workmeter.counts()
        edge = common_view_edge(i, feat_i, j, feat_j, d_m, self.scenario.sensors.uwb.sigma_m, self.camera, cfg)
        self._cv_cache[key] = (edge, workmeter.since(before))
        return edge

    def all_measurements(self, period: int = 0) -> tuple[MeasurementSet, dict[int, OwnMeasurements]]:
        """Every measurement of the period, and each UAV's own share."""
        own = {i: self.own(i, period) for i in self.world.ids}
        ms = MeasurementSet()
        seen: set[tuple[int, int]] = set()
        for o in own.values():
            for r in o.ranges:
                if (r.i, r.j) not in seen:
                    seen.add((r.i, r.j))
                    ms.ranges.append(r)
            ms.detections.extend(o.detections)
        comm = self.world.comm_neighbours(period)
        for r in sorted(ms.ranges, key=lambda r: (r.i, r.j)):
            if r.j in comm[r.i]:
                e = self.common_view(r.i, own[r.i].features, r.j, own[r.j].features, r.d_m, period)
                if e is not None:
                    ms.common_views.append(e)
        ms.ranges.sort(key=lambda r: (r.i, r.j))
        return ms, own
