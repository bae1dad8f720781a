"""Experiment runners reproducing the 2018 paper's section VII (static, tracking, runtime).

Every trial is keyed by (seed, purpose, setting, index) and appended as one JSON line to a
per-setting file under the output folder, so an interrupted run resumes where it stopped
(trials already on disk are skipped; a torn last line is ignored). Summaries (markdown,
CSV, PNG) are rebuilt from whatever is on disk.

Evaluation: per-node error ||p_i - p'_i|| after the best O(3) alignment of each estimate
to ground truth (``align.node_errors``), over the largest connected component of the
period's range graph (relative placement of disconnected parts is unobservable). Static
methods run on that component; the trackers keep every node and are scored on it.
The static benchmark also scores the uniquely localisable part, with the same definition
for every method (every method always sees the whole component):

- "largest rigid": the largest certified globally rigid vertex set (``rigid``), aligned and
  scored on those nodes only;
- "rigid sets": every certified globally rigid set, each aligned separately and scored on its
  nodes (a node in two sets counts twice). Two such sets that share fewer than 4 vertices
  are not held together by the ranges, so each is determined only up to its own isometry,
  just as the whole formation is. This covers every certified localisable node, not only
  the largest set's (at R = 40 m the largest set has ~6 of ~30 nodes).

Methods: the paper's algorithms under their plain names (``wcs``, ``arap``, ``sdp``, ``ekf``,
``wckf``) and each of our additions under a labelled name (``+smacof``, ``wckf+refined``,
``iekf``; :data:`VARIANTS` says what each adds). Tracking runs in the regime of
``TrackingSettings.motion`` (the paper's expanding swarm by default, generate.py), with the
filters' process noise from :func:`filter_noise` and the controls on or off.

On the paper's static geometry (50 nodes in 300 x 100 x 100 m) the mean degree is 3.6 (R =
40) to 5.5 (R = 50); most nodes hang on fewer than 4 ranges and have a continuum of
placements, so the all-node error (40-50 m for every method) measures how each method
places unconstrained nodes, not localisation accuracy.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from uavrel.formation.align import node_errors
from uavrel.formation.arap import REFINE_ITERS, ArapConfig, arap
from uavrel.formation.ekf import (TRACKING_NOISE_GAIN, TRACKING_SIGMA_A_CONTROL_MPS2,
                                  TRACKING_SIGMA_A_MPS2, EKFTracker, KfConfig, ekf_static,
                                  tracking_kf)
from uavrel.formation.generate import (ExpandingConfig, MotionConfig, motion_controls, rng_for,
                                       static_topology)
from uavrel.formation.rangegraph import RangeGraph, measure_ranges
from uavrel.formation.rigid import globally_rigid_sets
from uavrel.formation.sdp import SDP_REFINE_ITERS, SdpConfig, sdp
from uavrel.formation.stress import smacof
from uavrel.formation.stitch import StitchConfig
from uavrel.formation.wckf import WCKFTracker, WckfConfig
from uavrel.formation.wcs import WcsConfig, wcs

log = logging.getLogger(__name__)
Clock = Callable[[], float]
Progress = Callable[[int], None]

#: The paper's algorithms under their plain names; our additions under labelled names
#: (module doc of each: arap.py, sdp.py, ekf.py, wckf.py).
STATIC_METHODS = ("wcs", "arap", "sdp", "ekf", "wcs+smacof", "arap+smacof", "sdp+smacof", "iekf",
                  "arap_mds")
TRACK_METHODS = ("wckf", "wckf+refined", "arap", "ekf", "sdp", "arap+smacof", "ekf+smacof",
                 "sdp+smacof", "iekf", "wcs", "wcs+smacof")
PAPER_BASELINES = ("arap", "ekf", "sdp")
REFINED_BASELINES = ("arap+smacof", "ekf+smacof", "sdp+smacof")
#: What each labelled variant adds to the published algorithm (printed under every table).
VARIANTS = {
    "wcs": "eq. 9 over every patch and LMCC (contained duplicates dropped), from MDS-MAP; no final refinement",
    "arap": "eq. 4 (patches, AAAP start, 40 ALS iterations); no final refinement",
    "sdp": "the L1 + spread relaxation, top-3 eigenvector read-out",
    "ekf": "constant-velocity EKF, new UAVs placed by MDS-MAP",
    "wckf": "eqs. 12-20 as printed: eq. 15 over the stitched components, eq. 16 noise from their residuals",
    "wcs+smacof": "WCS + 100 SMACOF iterations on every range",
    "arap+smacof": "ARAP + 100 SMACOF iterations on every range",
    "sdp+smacof": "SDP + 300 SMACOF iterations on every range",
    "ekf+smacof": "EKF with new UAVs placed by MDS-MAP + SMACOF",
    "iekf": "iterated EKF (5 passes static, 3 tracking)",
    "wckf+refined": ("WCKF + along-range update, shared-realisation noise, adaptive noise scale, "
                     "refined WCS observation, restart (wckf.py)"),
    "arap_mds": "ablation: ARAP from WCS's MDS-MAP start",
}


@dataclass(frozen=True)
class MethodConfigs:
    wcs: WcsConfig = field(default_factory=lambda: WcsConfig(refine_iters=0, patches="all"))
    arap: ArapConfig = field(default_factory=ArapConfig)
    sdp: SdpConfig = field(default_factory=SdpConfig)


# ---------------------------------------------------------------- resumable JSONL storage

def read_jsonl(path: Path) -> list[dict]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            log.warning("ignoring a torn line in %s", path)
    return out


def append_jsonl(path: Path, rec: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:
        fh.write(json.dumps(rec) + "\n")
        fh.flush()


class SettingsMismatch(ValueError):
    """The output folder holds trials made with other settings; resuming would mix them."""


def check_settings(folder: Path, s, varying: tuple[str, ...]) -> None:
    """Record the settings of a benchmark folder; refuse to resume with different ones.
    Fields in ``varying`` (counts and sweeps) may change between resumptions."""
    fixed = {k: v for k, v in settings_to_json(s).items() if k not in varying}
    path = folder / "settings.json"
    if path.exists():
        old = json.loads(path.read_text())
        if old != fixed:
            diff = sorted(k for k in set(old) | set(fixed) if old.get(k) != fixed.get(k))
            raise SettingsMismatch(f"{folder} was made with other settings ({', '.join(diff)}); "
                                   "use another --out")
    else:
        folder.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(fixed, indent=1))


def _key(R: float, sigma: float) -> str:
    return f"R{R:g}_s{sigma:g}"


def run_static_method(name: str, g: RangeGraph, cfgs: MethodConfigs) -> np.ndarray:
    return run_static_methods((name,), g, cfgs)[0][name]


def run_static_methods(names, g: RangeGraph, cfgs: MethodConfigs,
                       clock: Clock = time.perf_counter) -> tuple[dict[str, np.ndarray], dict[str, float], dict]:
    """Every method of ``names`` on one connected graph: positions, seconds and notes (SDP status).

    A ``+smacof`` variant refines its base method's answer, so the base is solved once and both
    are scored on the same solve (a variant's time includes its base's)."""
    out: dict[str, np.ndarray] = {}
    secs: dict[str, float] = {}
    notes: dict = {}
    base: dict[str, tuple[np.ndarray, float]] = {}

    def solve_base(b: str) -> tuple[np.ndarray, float]:
        if b not in base:
            t0 = clock()
            if b == "wcs":
                P = wcs(g, cfgs.wcs).positions
            elif b == "arap":
                P = arap(g, cfgs.arap).positions
            elif b == "sdp":
                res = sdp(g, replace(cfgs.sdp, refine_iters=0))
                notes["sdp_status"] = res.status
                P = res.positions
            else:
                raise ValueError(f"unknown method {b!r}")
            base[b] = (P, clock() - t0)
        return base[b]

    for name in names:
        t0 = clock()
        if name in ("wcs", "arap", "sdp"):
            P, dt = solve_base(name)
            out[name], secs[name] = P, dt
            continue
        if name.endswith("+smacof") and name[:-7] in ("wcs", "arap", "sdp"):
            P0, dt = solve_base(name[:-7])
            t0 = clock()
            iters, tol = (SDP_REFINE_ITERS, 1e-9) if name == "sdp+smacof" else (REFINE_ITERS, 1e-7)
            out[name], _ = smacof(P0, g.edges, g.d_m, max_iter=iters, rel_tol=tol)
            secs[name] = dt + clock() - t0
            continue
        if name == "arap_mds":                   # ablation: ARAP from WCS's MDS-MAP start
            out[name] = arap(g, replace(cfgs.arap, stitch=replace(cfgs.arap.stitch, init="mdsmap"))).positions
        elif name == "ekf":
            out[name] = ekf_static(g, KfConfig(iekf_iters=1, gate=False, range_sigma_m=1.0))
        elif name == "iekf":
            out[name] = ekf_static(g, KfConfig(iekf_iters=5, gate=False, range_sigma_m=1.0))
        else:
            raise ValueError(f"unknown method {name!r}")
        secs[name] = clock() - t0
    return out, secs, notes


# ---------------------------------------------------------------- static (Fig. 7)

@dataclass(frozen=True)
class StaticSettings:
    n: int = 50
    box_m: tuple[float, float, float] = (300.0, 100.0, 100.0)
    radii_m: tuple[float, ...] = (40, 45, 50, 55, 60, 65, 70, 75)
    sigmas_m: tuple[float, ...] = (1, 2, 5)
    topologies: int = 20
    seed: int = 2018
    methods: tuple[str, ...] = ("wcs", "arap", "sdp", "ekf", "wcs+smacof", "arap+smacof", "sdp+smacof")


def static_trial(s: StaticSettings, R: float, sigma: float, k: int, cfgs: MethodConfigs,
                 clock: Clock = time.perf_counter) -> dict:
    X = static_topology(s.n, s.box_m, rng_for(s.seed, "static-topology", k))
    g = measure_ranges(X, R, sigma, rng_for(s.seed, "static-ranges", int(R * 1000), int(sigma * 1000), k))
    nodes = g.largest_component()
    sub, Xt = g.induced(nodes), X[nodes]
    sets = [np.array(sorted(c), dtype=int) for c in globally_rigid_sets(sub)]
    rigid = sets[0] if sets else np.zeros(0, dtype=int)
    rec = {"topology": k, "n_lcc": int(len(nodes)), "mean_degree": float(sub.degree().mean()),
           "n_rigid": int(len(rigid)), "n_rigid_sets": len(sets),
           "n_rigid_set_nodes": int(sum(len(c) for c in sets)),     # memberships: a node in
           "n_rigid_distinct": int(len(set().union(*map(set, sets)))) if sets else 0,  # two sets counts twice
           "errors": {}, "errors_rigid": {}, "errors_rigid_sets": {}, "time_s": {}}
    est, secs, notes = run_static_methods(s.methods, sub, cfgs, clock)
    rec["time_s"] = secs
    rec["sdp_status"] = notes.get("sdp_status")
    for name in s.methods:
        P = est[name]
        rec["errors"][name] = [round(float(e), 4) for e in node_errors(P, Xt)]
        rec["errors_rigid"][name] = [round(float(e), 4) for e in node_errors(P[rigid], Xt[rigid])] \
            if len(rigid) >= 4 else []
        rec["errors_rigid_sets"][name] = [round(float(e), 4) for c in sets
                                          for e in node_errors(P[c], Xt[c])]
    return rec


def _resume(path: Path, key: str, n: int, trial: Callable[[int], dict], progress: Progress) -> None:
    """Run the trials 0..n-1 that ``path`` does not hold yet (records keyed by ``key``), appending
    each as it finishes: an interrupted benchmark resumes where it stopped."""
    done = {r[key] for r in read_jsonl(path)}
    for k in range(n):
        if k not in done:
            append_jsonl(path, trial(k))
        progress(1)


def run_static(s: StaticSettings, out: Path, cfgs: MethodConfigs = MethodConfigs(),
               progress: Progress = lambda k: None) -> None:
    check_settings(out / "static", s, ("radii_m", "sigmas_m", "topologies", "methods"))
    for R in s.radii_m:
        for sigma in s.sigmas_m:
            _resume(out / "static" / f"{_key(R, sigma)}.jsonl", "topology", s.topologies,
                    lambda k, R=R, sigma=sigma: static_trial(s, R, sigma, k, cfgs), progress)


# ---------------------------------------------------------------- tracking (Tables III-IV)

@dataclass(frozen=True)
class TrackingSettings:
    settings: tuple[tuple[float, float], ...] = ((55, 1), (55, 5), (45, 1), (45, 5))
    runs: int = 5
    motion: ExpandingConfig | MotionConfig = field(default_factory=ExpandingConfig)
    seed: int = 2018
    controls: bool = False          # give the filters each UAV's acceleration (eq. 12's B u;
                                    # ekf module doc): --controls. The paper does not say.
    methods: tuple[str, ...] = ("wckf", "wckf+refined", "arap", "ekf", "sdp", "arap+smacof",
                                "ekf+smacof", "sdp+smacof")


def filter_noise(motion: ExpandingConfig | MotionConfig) -> tuple[float, str, float | None]:
    """(sigma_a m/s^2, noise gain, sigma_a once controls are applied) of the filters for a regime.

    Fast regime: the measured constants of ``ekf.tracking_kf``. Expanding regime, from its
    definition: a new velocity each slot, independent of the last, so the per-axis velocity
    change has variance 2 E[s^2] / 3 (speed s uniform in [min, max]) and the acceleration is
    that change over dt, integrated at constant acceleration (Definition 1's B, "midpoint");
    with controls only the collision pushes and wall clipping are unexplained (0.5 m/s^2, an
    allowance: they move a UAV by centimetres per slot)."""
    if isinstance(motion, ExpandingConfig):
        lo, hi = motion.min_speed_mps, motion.max_speed_mps
        es2 = (hi ** 3 - lo ** 3) / (3 * (hi - lo)) if hi > lo else hi * hi
        return float(np.sqrt(2 * es2 / 3) / motion.dt_s), "midpoint", 0.5
    return TRACKING_SIGMA_A_MPS2, TRACKING_NOISE_GAIN, TRACKING_SIGMA_A_CONTROL_MPS2


def paper_wckf_config(kf: KfConfig) -> WckfConfig:
    """WCKF as the paper prints it (``wckf``): WCS over every patch and LMCC without a final
    refinement, eq. 15 over the stitched components' rotated local coordinates, eq. 16 with a
    variance per stitched term (the paper's Sigma_p, Sigma_c are not given: each term's squared
    residual per axis, floored at the range variance), no adaptive scale, no restart."""
    return WckfConfig(kf=kf, wcs=WcsConfig(stitch=StitchConfig(init="mdsmap", max_iter=40),
                                           refine_iters=0, patches="all"),
                      wcs_restart=False, observe="components", adaptive_noise=False,
                      along_range=False, edge_dof=False)


def tracking_trial(s: TrackingSettings, R: float, sigma: float, run: int, cfgs: MethodConfigs,
                   clock: Clock = time.perf_counter) -> dict:
    traj, acc = motion_controls(s.motion, rng_for(s.seed, "tracking-motion", run))
    sigma_a, gain, sigma_ac = filter_noise(s.motion)
    kf = tracking_kf(sigma, sigma_a, gain, sigma_ac)
    trackers = {"wckf": lambda: WCKFTracker(paper_wckf_config(kf)),
                "wckf+refined": lambda: WCKFTracker(WckfConfig(kf=kf)),   # warm-started WCS, 40 iterations
                "ekf": lambda: EKFTracker(replace(kf, iekf_iters=1, init="mdsmap")),
                "ekf+smacof": lambda: EKFTracker(replace(kf, iekf_iters=1, init="mdsmap+smacof")),
                "iekf": lambda: EKFTracker(replace(kf, iekf_iters=3))}
    live = {m: trackers[m]() for m in s.methods if m in trackers}
    static = [m for m in s.methods if m not in trackers]
    per_slot = {m: [] for m in s.methods}
    t_s = {m: 0.0 for m in s.methods}
    lcc_sizes, degrees, inaccurate = [], [], 0
    dt = s.motion.dt_s
    for t in range(s.motion.slots):
        X = traj[t]
        g = measure_ranges(X, R, sigma, rng_for(s.seed, "tracking-ranges", int(R * 1000),
                                                int(sigma * 1000), run, t))
        ranges = [(int(i), int(j), float(d)) for (i, j), d in zip(g.edges, g.d_m)]
        nodes = g.largest_component()
        sub = g.induced(nodes)
        lcc_sizes.append(int(len(nodes)))
        degrees.append(round(float(g.degree().mean()), 3))
        u = {k: acc[t - 1, k] for k in range(len(X))} if s.controls and t > 0 else None
        for m, tr in live.items():
            t0 = clock()
            est = tr.step(ranges, t * dt, u)
            t_s[m] += clock() - t0
            P = np.array([est.get(int(i), np.zeros(3)) for i in nodes])
            per_slot[m].append(round(float(node_errors(P, X[nodes]).mean()), 4))
        if static:
            est, secs, notes = run_static_methods(static, sub, cfgs, clock)
            inaccurate += notes.get("sdp_status") == "optimal_inaccurate"
            for m in static:
                t_s[m] += secs[m]
                per_slot[m].append(round(float(node_errors(est[m], X[nodes]).mean()), 4))
    return {"run": run, "per_slot": per_slot, "time_s": t_s, "lcc": lcc_sizes,
            "mean_degree": degrees, "sdp_inaccurate": inaccurate}


def run_tracking(s: TrackingSettings, out: Path, cfgs: MethodConfigs = MethodConfigs(),
                 progress: Progress = lambda k: None) -> None:
    check_settings(out / "tracking", s, ("settings", "runs"))
    for R, sigma in s.settings:
        _resume(out / "tracking" / f"{_key(R, sigma)}.jsonl", "run", s.runs,
                lambda k, R=R, sigma=sigma: tracking_trial(s, R, sigma, k, cfgs), progress)


# ---------------------------------------------------------------- runtime (Fig. 6)

@dataclass(frozen=True)
class RuntimeSettings:
    sizes: tuple[int, ...] = (50, 100, 200, 400)
    radius_m: float = 60.0
    sigma_m: float = 1.0
    topologies: int = 5
    seed: int = 2018
    methods: tuple[str, ...] = ("wcs", "arap")
    repeats: int = 3               # each method timed this often (interleaved); the minimum is kept


def runtime_trial(s: RuntimeSettings, n: int, k: int, cfgs: MethodConfigs,
                  clock: Clock = time.perf_counter) -> dict:
    """Density of the static benchmark kept constant: the box grows along x with n.

    Timing on a shared machine: the methods are run ``repeats`` times in turn (wcs, arap,
    wcs, arap, ...) and each keeps its fastest run, the least disturbed by other load; the
    per-run times are stored too (``times_s``). Results are identical across repeats."""
    box = (300.0 * n / 50, 100.0, 100.0)
    X = static_topology(n, box, rng_for(s.seed, "runtime-topology", n, k))
    g = measure_ranges(X, s.radius_m, s.sigma_m, rng_for(s.seed, "runtime-ranges", n, k))
    nodes = g.largest_component()
    sub = g.induced(nodes)
    rec = {"topology": k, "n": n, "n_lcc": int(len(nodes)), "time_s": {}, "times_s": {},
           "iterations": {}, "mean_error_m": {}}
    for _ in range(max(s.repeats, 1)):
        for m in s.methods:
            t0 = clock()
            if m == "wcs":
                res = wcs(sub, cfgs.wcs); P, it = res.positions, res.stitch.iterations
            elif m == "arap":
                res = arap(sub, cfgs.arap); P, it = res.positions, res.iterations
            else:
                P, it = run_static_method(m, sub, cfgs), 0
            rec["times_s"].setdefault(m, []).append(clock() - t0)
            rec["iterations"][m] = int(it)
            rec["mean_error_m"][m] = float(node_errors(P, X[nodes]).mean())
    rec["time_s"] = {m: min(v) for m, v in rec["times_s"].items()}
    return rec


def run_runtime(s: RuntimeSettings, out: Path, cfgs: MethodConfigs = MethodConfigs(),
                progress: Progress = lambda k: None) -> None:
    check_settings(out / "runtime", s, ("sizes", "topologies", "methods"))
    for n in s.sizes:
        _resume(out / "runtime" / f"n{n}.jsonl", "topology", s.topologies,
                lambda k, n=n: runtime_trial(s, n, k, cfgs), progress)


def settings_to_json(s) -> dict:
    out = json.loads(json.dumps(asdict(s)))
    if isinstance(s, TrackingSettings):
        out["regime"] = "expanding" if isinstance(s.motion, ExpandingConfig) else "fast"
    return out
