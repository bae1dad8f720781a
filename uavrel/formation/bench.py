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
from uavrel.formation.arap import ArapConfig, arap
from uavrel.formation.ekf import (TRACKING_NOISE_GAIN, TRACKING_SIGMA_A_CONTROL_MPS2,
                                  TRACKING_SIGMA_A_MPS2, EKFTracker, KfConfig, ekf_static,
                                  tracking_kf)
from uavrel.formation.generate import MotionConfig, random_motion_controls, rng_for, static_topology
from uavrel.formation.rangegraph import RangeGraph, measure_ranges
from uavrel.formation.rigid import globally_rigid_sets
from uavrel.formation.sdp import SdpConfig, sdp
from uavrel.formation.wckf import WCKFTracker, WckfConfig
from uavrel.formation.wcs import WcsConfig, wcs

log = logging.getLogger(__name__)
Clock = Callable[[], float]
Progress = Callable[[int], None]

STATIC_METHODS = ("wcs", "arap", "sdp", "ekf", "arap_mds")
TRACK_METHODS = ("wckf", "arap", "ekf", "sdp", "iekf", "wcs")
PAPER_BASELINES = ("arap", "ekf", "sdp")
PAPER_TABLE3 = {(55, 1): 21.6, (55, 5): 32.5, (45, 1): 27.9, (45, 5): 35.9}
PAPER_TABLE4 = {(55, 1): 28.2, (55, 5): 41.0, (45, 1): 48.2, (45, 5): 46.5}


@dataclass(frozen=True)
class MethodConfigs:
    wcs: WcsConfig = field(default_factory=WcsConfig)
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
    if name == "wcs":
        return wcs(g, cfgs.wcs).positions
    if name == "arap":
        return arap(g, cfgs.arap).positions
    if name == "arap_mds":                   # ablation: ARAP from WCS's MDS-MAP start
        return arap(g, replace(cfgs.arap, stitch=replace(cfgs.arap.stitch, init="mdsmap"))).positions
    if name == "sdp":
        return sdp(g, cfgs.sdp).positions
    if name == "ekf":
        return ekf_static(g, KfConfig(iekf_iters=5, gate=False, range_sigma_m=1.0))
    raise ValueError(f"unknown method {name!r}")


# ---------------------------------------------------------------- static (Fig. 7)

@dataclass(frozen=True)
class StaticSettings:
    n: int = 50
    box_m: tuple[float, float, float] = (300.0, 100.0, 100.0)
    radii_m: tuple[float, ...] = (40, 45, 50, 55, 60, 65, 70, 75)
    sigmas_m: tuple[float, ...] = (1, 2, 5)
    topologies: int = 20
    seed: int = 2018
    methods: tuple[str, ...] = STATIC_METHODS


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
           "n_rigid_set_nodes": int(sum(len(c) for c in sets)),
           "errors": {}, "errors_rigid": {}, "errors_rigid_sets": {}, "time_s": {}}
    for name in s.methods:
        t0 = clock()
        P = run_static_method(name, sub, cfgs)
        rec["time_s"][name] = clock() - t0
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
    motion: MotionConfig = field(default_factory=MotionConfig)
    seed: int = 2018
    sigma_a_mps2: float = TRACKING_SIGMA_A_MPS2     # filter process noise (ekf.tracking_kf)
    noise_gain: str = TRACKING_NOISE_GAIN           # velocity-first gain, both filters
    controls: bool = False          # give both filters each UAV's acceleration (eq. 12's B u;
                                    # ekf module doc): --controls
    sigma_a_control_mps2: float = TRACKING_SIGMA_A_CONTROL_MPS2
    methods: tuple[str, ...] = ("wckf", "arap", "ekf", "sdp")


def tracking_trial(s: TrackingSettings, R: float, sigma: float, run: int, cfgs: MethodConfigs,
                   clock: Clock = time.perf_counter) -> dict:
    traj, acc = random_motion_controls(s.motion, rng_for(s.seed, "tracking-motion", run))
    kf = tracking_kf(sigma, s.sigma_a_mps2, s.noise_gain, s.sigma_a_control_mps2)
    trackers = {"wckf": WCKFTracker(WckfConfig(kf=kf)),      # its own WCS (40 iterations, warm-started)
                "ekf": EKFTracker(replace(kf, iekf_iters=1)),
                "iekf": EKFTracker(replace(kf, iekf_iters=3))}
    per_slot = {m: [] for m in s.methods}
    t_s = {m: 0.0 for m in s.methods}
    lcc_sizes = []
    for t in range(s.motion.slots):
        X = traj[t]
        g = measure_ranges(X, R, sigma, rng_for(s.seed, "tracking-ranges", int(R * 1000),
                                                int(sigma * 1000), run, t))
        ranges = [(int(i), int(j), float(d)) for (i, j), d in zip(g.edges, g.d_m)]
        nodes = g.largest_component()
        sub = g.induced(nodes)
        lcc_sizes.append(int(len(nodes)))
        for m in s.methods:
            t0 = clock()
            if m in trackers:
                u = {k: acc[t - 1, k] for k in range(len(X))} if s.controls and t > 0 else None
                est = trackers[m].step(ranges, t * s.motion.dt_s, u)
                P = np.array([est.get(int(i), np.zeros(3)) for i in nodes])
            else:
                P = run_static_method(m, sub, cfgs)
            t_s[m] += clock() - t0
            per_slot[m].append(round(float(node_errors(P, X[nodes]).mean()), 4))
    return {"run": run, "per_slot": per_slot, "time_s": t_s, "lcc": lcc_sizes}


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
    return json.loads(json.dumps(asdict(s)))
