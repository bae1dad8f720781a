"""Benchmark of the rendered vision front end and of the same pipeline on real photographs.

Prints, for random neighbour pairs over the rendered scene: edge yield among pairs
whose true overlap is at least 30%, accuracy of accepted edges (camera frame; the
body-frame rotation error is the same angle, since both UAVs share T_bc), render /
ORB / verification times, and the compressed feature payload; then, for every
adjacent pair of views in the real sets, the rotation and translation-direction
errors.

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python tools/bench_vision.py --pairs 200

Then the sending policies side by side (tools/_policies.py, or ``--policies``; ``--policy
NAME=budget:400,bits:128,step:0.25,coder:lzma`` adds one): for each, the bytes of one Init_cmd (its
feature blob in an envelope with one UAV's pose, three ranges and two detections), edge yield,
accepted-edge accuracy (median and worst rotation and direction errors) and matching+verification
time, on the rendered pairs (with gravity hints, as deployed) and on the real photographs.
``--asymmetric`` adds, beside each lossy policy, the pair matched by a receiver that holds its own
features in full: "NAME >" is the first UAV's full set (every feature, full keypoint precision, the
sent descriptor tests) against the second's sent set, "NAME <>" the fusion (weighted by fit sigmas)
of that edge with the second UAV's full set against the first's sent set -- an edge each end
computes for itself. The Init_cmd bytes are the policy's; such an edge would still have to be
published to the other nodes that need it.

Each pair is verified as deployed (with the UAVs' IMU up vectors as gravity hints, the
scenario default) and, from the same features, without hints; times are of the first.

Pairs are generated here by default: UAV i uniform in a 1000 m box at 20-120 m altitude,
UAV j 10-100 m away horizontally (±20 m in altitude), heading within ±30° of i's, roll/pitch
within ±3°. With ``--scenario FILE`` they are instead random radio-neighbour pairs (within the
scenario's communication range) of that scenario's formations over ``--scenario-seeds`` seeds,
seen with its camera (intrinsics and mounting; ``--fx``/``--pitch-down`` are then ignored):

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python tools/bench_vision.py --pairs 200 \
        --scenario scenarios/paper-20.yaml --scenario-seeds 10

``--shared-views`` (with ``--scenario``) prints instead, over every UAV of the formations, the
fraction of its features that at least one radio neighbour sees (ground truth): the bound on a
policy that would send a broadcast Init_cmd's features only where a neighbour could share them.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import cv2
import numpy as np

import sys

from uavrel.camera import Camera, mounting
from uavrel.graph.measurements import Detection, Range
from uavrel.net.codec import Envelope, encode as encode_envelope
from uavrel.scenario import CommonViewConfig
from uavrel.schemes.messages import InitCmd
from uavrel.sensors.frontend import Features
from uavrel.sensors.sendpolicy import features_to_match_own, features_to_send
from uavrel.lie import Pose, R_from_ypr, so3_exp, so3_log
from uavrel.vision.codec import decode_features, encode_features, raw_size_bytes
from uavrel.vision.config import RenderedConfig
from uavrel.vision.orb import OrbExtractor
from uavrel.vision.realviews import middlebury_set, relative_pose, strecha_set
from uavrel.vision.rendered import RenderedFrontEnd, reproject, seen_in, true_overlap
from uavrel.vision.verify import RelPoseCam, VerifyDebug, VerifyParams, estimate_relative_pose

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-views"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _policies import POLICIES, policy_config  # noqa: E402


def init_cmd_bytes(f: Features) -> int:
    """Bytes of an Init_cmd envelope carrying these features, one pose, three ranges and two detections."""
    msg = InitCmd(1, Pose(np.eye(3), np.array([10.0, 20.0, 120.0])), 2,
                  tuple(Range(1, j, 25.0 + j, 0.1) for j in (2, 3, 4)),
                  tuple(Detection(1, j, (400.5 + j, 260.25), 2.0) for j in (2, 3)), f)
    return len(encode_envelope(Envelope(msg, seq=1, phase=0, slot=1, tv_ns=1_000_000, tw_ns=1_000_000_000)))


class PolicyRows:
    """Per sending policy: Init_cmd bytes, features sent, and (overlap, accepted, rot err, dir err, time) per pair."""

    def __init__(self, names: list[str], base: CommonViewConfig, extra: dict[str, dict], asymmetric: bool = False) -> None:
        self.cfgs = {n: (policy_config(base, n) if n in POLICIES else CommonViewConfig.model_validate(
            {**base.model_dump(), **extra[n]})) for n in names}
        # with ``asymmetric``, each lossy policy also gets a row "NAME >": the first UAV of the pair
        # matches its own full set (features_to_match_own) against the second's sent set
        self.asym = {f"{n} >": n for n in names if asymmetric and self._lossy(self.cfgs[n])}
        self.bytes: dict[str, list[int]] = {n: [] for n in names}
        self.nfeat: dict[str, list[int]] = {n: [] for n in names}
        self.rows: dict[str, list[tuple]] = {n: [] for n in [*names, *self.asym, *(a.replace(">", "<>") for a in self.asym)]}

    @staticmethod
    def _lossy(c: CommonViewConfig) -> bool:
        return bool(c.feature_budget) or c.descriptor_bits < 256 or c.keypoint_step_px > 0.125

    def verify_pair(self, fi: Features, fj: Features, K: np.ndarray, min_inliers: int, params: VerifyParams,
                    truth: tuple[np.ndarray, np.ndarray], overlap: float, **hints) -> None:
        """Every policy on the pair (i, j) of raw features: both sent sets; with ``asymmetric`` also
        i's own full set against j's sent set ("NAME >"), and the fusion of that edge with j's own
        full set against i's sent set ("NAME <>": each end computes one, either alone if the other fails)."""
        sent = {}
        for name in self.cfgs:
            sent[name] = self.sent(name, fi), self.sent(name, fj)
            self.verify(name, *sent[name], K, min_inliers, params, truth, overlap, **hints)
        for an, name in self.asym.items():
            si, sj = sent[name]
            t = time.perf_counter()
            a = estimate_relative_pose(features_to_match_own(fi, self.cfgs[name]), sj, K, min_inliers, params=params,
                                       **hints)
            dt = time.perf_counter() - t
            self.record(an, a, dt, truth, overlap)
            t = time.perf_counter()
            b = estimate_relative_pose(si, features_to_match_own(fj, self.cfgs[name]), K, min_inliers, params=params,
                                       **hints)
            self.record(an.replace(">", "<>"), fuse_edges(a, b), dt + time.perf_counter() - t, truth, overlap)

    def sent(self, name: str, f: Features) -> Features:
        """What a UAV sends under policy ``name``, as its neighbour decodes it (the round trip is checked)."""
        g = features_to_send(f, self.cfgs[name])
        blob = encode_features(g)
        h = decode_features(blob)
        assert np.array_equal(h.keypoints_px, g.keypoints_px) and np.array_equal(h.descriptors, g.descriptors)
        self.bytes[name].append(init_cmd_bytes(g)); self.nfeat[name].append(len(g))
        return h

    def verify(self, name: str, fi: Features, fj: Features, K: np.ndarray, min_inliers: int, params: VerifyParams,
               truth: tuple[np.ndarray, np.ndarray], overlap: float, **hints) -> None:
        t = time.perf_counter()
        res = estimate_relative_pose(fi, fj, K, min_inliers, params=params, **hints)
        self.record(name, res, time.perf_counter() - t, truth, overlap)

    def record(self, name: str, res, dt: float, truth: tuple[np.ndarray, np.ndarray], overlap: float) -> None:
        if res is None:
            self.rows[name].append((overlap, False, np.nan, np.nan, dt))
        else:
            self.rows[name].append((overlap, True, _rot_err(res.R_ci_cj, truth[0]), _angle_between(res.t_dir_ci, truth[1]), dt))

    def print(self, title: str, min_overlap: float | None) -> None:
        """One line per policy; yield among pairs with true overlap >= min_overlap (None: all pairs)."""
        names = [x for n in self.cfgs for x in ((n, f"{n} >", f"{n} <>") if f"{n} >" in self.asym else (n,))]
        ref = names[0]
        print(f"-- sending policies, {title} (yield relative to {ref!r}; accuracy of accepted edges, deg)")
        print(f"{'policy':14s} {'budget':>6s} {'bits':>5s} {'step':>5s} {'coder':>5s} {'feat':>5s} {'B/Init_cmd':>10s} "
              f"{'x ref':>6s} {'yield':>13s} {'rel':>6s} {'rot med':>7s} {'rot max':>7s} {'dir med':>7s} {'dir max':>7s} "
              f"{'match+verify ms med/p90':>24s}")
        base_b, base_y = None, None
        for n in names:
            base = n.removesuffix(" <>").removesuffix(" >")
            c, r = self.cfgs[base], self.rows[n]
            ov = np.array([x[0] for x in r]); acc = np.array([x[1] for x in r], bool)
            er = np.array([x[2] for x in r]); et = np.array([x[3] for x in r]); dt = np.array([x[4] for x in r]) * 1e3
            sel = ov >= min_overlap if min_overlap is not None else np.ones(len(r), bool)
            y = acc[sel].mean() if sel.any() else np.nan
            b = float(np.mean(self.bytes[base]))
            if base_b is None:
                base_b, base_y = b, y
            a = acc
            med = lambda v: float(np.median(v[a])) if a.any() else np.nan  # noqa: E731
            mx = lambda v: float(np.max(v[a])) if a.any() else np.nan  # noqa: E731
            bits = f"{c.descriptor_bits}{'L' if c.descriptor_bit_order == 'learned' and c.descriptor_bits < 256 else ''}"
            print(f"{n[:14]:14s} {c.feature_budget or 'all':>6} {bits:>5s} {c.keypoint_step_px:5.3f} "
                  f"{c.feature_coder:>5s} {np.mean(self.nfeat[base]):5.0f} {b:10.0f} {base_b / b:6.2f} "
                  f"{f'{acc[sel].sum()}/{sel.sum()} {y * 100:5.1f}%':>13s} {y / base_y * 100 if base_y else np.nan:5.1f}% "
                  f"{med(er):7.3f} {mx(er):7.3f} {med(et):7.3f} {mx(et):7.3f} "
                  f"{f'{np.median(dt):.1f} / {np.percentile(dt, 90):.1f}':>24s}")


def fuse_edges(a: RelPoseCam | None, b: RelPoseCam | None) -> RelPoseCam | None:
    """Two estimates of the same pose of camera j in camera i, weighted by their fit sigmas
    (rotation: geodesic interpolation; direction: the weighted mean, normalised); either alone
    when the other is None."""
    if a is None or b is None:
        return a or b
    def w(sa, sb):  # weight of b
        return 0.5 if not sa or not sb else sa**2 / (sa**2 + sb**2)
    wr, wd = w(a.sigma_rot_rad, b.sigma_rot_rad), w(a.sigma_dir_rad, b.sigma_dir_rad)
    R = a.R_ci_cj @ so3_exp(wr * so3_log(a.R_ci_cj.T @ b.R_ci_cj))
    t = (1 - wd) * a.t_dir_ci + wd * b.t_dir_ci
    return RelPoseCam(R, t / np.linalg.norm(t), a.inliers + b.inliers, a.matches + b.matches, a.model)


def _pairs(n: int, rng: np.random.Generator) -> list[tuple[Pose, Pose]]:
    out = []
    for _ in range(n):
        p = np.array([*rng.uniform(-500, 500, 2), rng.uniform(20, 120)])
        yaw = rng.uniform(-np.pi, np.pi)
        d, a = rng.uniform(10, 100), rng.uniform(-np.pi, np.pi)
        q = p + np.array([d * np.cos(a), d * np.sin(a), rng.uniform(-20, 20)])
        q[2] = np.clip(q[2], 20, 120)
        Ti = Pose(R_from_ypr(yaw, *np.radians(rng.uniform(-3, 3, 2))), p)
        Tj = Pose(R_from_ypr(yaw + np.radians(rng.uniform(-30, 30)), *np.radians(rng.uniform(-3, 3, 2))), q)
        out.append((Ti, Tj))
    return out


def _scenario_pairs(path: str, seeds: int, n: int,
                    rng: np.random.Generator) -> tuple[list[tuple[Pose, Pose]], Camera, float]:
    """n random radio-neighbour pairs of a scenario's formations (seeds 1..seeds), its camera
    and its camera's pitch (deg)."""
    from uavrel.scenario import load_scenario
    from uavrel.sensors.suite import camera_of
    from uavrel.world.truth import World
    pool: list[tuple[Pose, Pose]] = []
    cam = None
    for seed in range(1, seeds + 1):
        s = load_scenario(path, [f"seed={seed}"])
        cam = camera_of(s)
        world = World(s)
        poses, comm = world.poses(0), world.comm_neighbours(0)
        pool += [(poses[i], poses[j]) for i in sorted(comm) for j in sorted(comm[i]) if i < j]
    pick = rng.choice(len(pool), size=min(n, len(pool)), replace=False)
    return [pool[k] for k in pick], cam, s.sensors.camera.pitch_down_deg


def _noisy(v: np.ndarray, rng: np.random.Generator, sigma_deg: float) -> np.ndarray:
    from uavrel.lie import so3_exp
    return so3_exp(np.radians(sigma_deg) * rng.standard_normal(3)) @ v


def _rot_err(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle (deg) via the log map (arccos of the trace loses precision below ~0.05 deg)."""
    return float(np.degrees(np.linalg.norm(so3_log(Ra.T @ Rb))))


def _angle_between(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def _ms(x: list[float]) -> str:
    a = np.array(x) * 1e3
    return f"median {np.median(a):6.1f} ms  p90 {np.percentile(a, 90):6.1f} ms  (n={len(a)})"


def bench_rendered(args: argparse.Namespace) -> None:
    cfg = RenderedConfig(n_features=args.features, ratio=args.ratio, ransac_pool_ratio=args.pool_ratio,
                         cv_threads=args.cv_threads)
    cam = Camera(args.fx, args.fx, 480.0, 270.0, 960, 540, mounting(args.pitch_down))
    rng = np.random.default_rng(args.seed + 1)
    if args.scenario:
        pairs, cam, args.pitch_down = _scenario_pairs(args.scenario, args.scenario_seeds, args.pairs, rng)
        args.fx = cam.fx
        print(f"pairs: {len(pairs)} radio-neighbour pairs of {args.scenario}, seeds 1-{args.scenario_seeds}")
    else:
        pairs = _pairs(args.pairs, rng)
    args.pairs = len(pairs)
    t0 = time.perf_counter()
    fe = RenderedFrontEnd(cam, cfg, args.seed)
    t_scene = time.perf_counter() - t0
    params = VerifyParams.from_config(cfg)
    rng_imu = np.random.default_rng(args.seed + 2)
    # The deployed configuration first (scenario default: gravity_hint on, each UAV's IMU up
    # vector travels with its features); the same pairs without hints beside it.
    variants = [("gravity hints (IMU up vectors, 0.5 deg noise)", True)]
    if args.gravity != "on":
        variants.append(("no gravity hints", False))
    if args.gravity == "off":
        variants = variants[1:]
    base_cv = CommonViewConfig()
    if args.scenario:
        from uavrel.scenario import load_scenario
        base_cv = load_scenario(args.scenario, []).sensors.common_view
    pol = PolicyRows(args.policies, base_cv, args.policy_extra, args.asymmetric)
    t_render, t_orb, t_ver, t_first = [], [], [], []
    load0 = os.getloadavg()[0]
    rows: dict[str, list] = {name: [] for name, _ in variants}
    c_render, c_orb, c_ver = [], [], []
    sizes, raws, nfeat = [], [], []

    def paint(k: int) -> None:
        # The first view of an area paints the scene tiles it needs (a UAV does so as it flies into
        # it; timed apart). One pair ahead, so a timed render does not find them just painted in cache.
        if k < len(pairs):
            for T in pairs[k]:
                t = time.perf_counter()
                fe.renderer.paint_tiles(T)
                t_first.append(time.perf_counter() - t)

    paint(0)
    for k, (Ti, Tj) in enumerate(pairs):
        paint(k + 1)
        feats, depths, raw_feats = [], [], []
        for uid, T in ((2 * k + 1, Ti), (2 * k + 2, Tj)):
            t, c = time.perf_counter(), time.process_time()
            img = fe.render(uid, T, 0)
            t_render.append(time.perf_counter() - t); c_render.append(time.process_time() - c)
            dep = fe.render(uid, T, 0, with_depth=True)[1]  # ground truth for the overlap only (not timed)
            t, c = time.perf_counter(), time.process_time()
            f = fe.extractor.extract(img)
            t_orb.append(time.perf_counter() - t); c_orb.append(time.process_time() - c)
            blob = encode_features(features_to_send(f, pol.cfgs["today"]) if "today" in pol.cfgs else f)
            g = decode_features(blob)
            assert np.array_equal(g.keypoints_px, f.keypoints_px) and np.array_equal(g.descriptors, f.descriptors)
            sizes.append(len(blob)); raws.append(raw_size_bytes(f)); nfeat.append(len(f)); raw_feats.append(f)
            feats.append(g); depths.append(dep)
        ov = min(true_overlap(cam, Ti, depths[0], Tj, depths[1]), true_overlap(cam, Tj, depths[1], Ti, depths[0]))
        Ci, Cj = Ti.compose(cam.T_bc), Tj.compose(cam.T_bc)
        rel = Ci.inverse().compose(Cj)
        # World up in each camera frame, from the true attitude plus IMU-like noise (0.5 deg).
        hints = {key: _noisy(T.compose(cam.T_bc).R.T @ np.array([0.0, 0.0, 1.0]), rng_imu, 0.5)
                 for key, T in (("up_ci", Ti), ("up_cj", Tj))}
        pol.verify_pair(raw_feats[0], raw_feats[1], cam.K, args.min_inliers, params, (rel.R, rel.t), ov, **hints)
        for name, use in variants:
            dbg = VerifyDebug()
            t, c = time.perf_counter(), time.process_time()
            res = estimate_relative_pose(feats[0], feats[1], cam.K, args.min_inliers, params=params, debug=dbg,
                                         **(hints if use else {}))
            if name == variants[0][0]:
                t_ver.append(time.perf_counter() - t); c_ver.append(time.process_time() - c)
            if res is None:
                rows[name].append((ov, False, np.nan, np.nan, dbg.reason))
            else:
                rows[name].append((ov, True, _rot_err(res.R_ci_cj, rel.R), _angle_between(res.t_dir_ci, rel.t), res.model,
                                   np.degrees(res.sigma_rot_rad), np.degrees(res.sigma_dir_rad)))
            if args.verbose:
                print(f"pair {k:3d} {name[:10]:10s} overlap {ov:.2f} matches {len(dbg.pairs):4d} z {dbg.ambiguity_z:6.2f} "
                      f"-> {rows[name][-1][1:]}")
    print(f"== rendered front end: {args.pairs} pairs, seed {args.seed}, fx {args.fx}, pitch down {args.pitch_down} deg, "
          f"N_c {args.features}, ratio {cfg.ratio}, pool {cfg.ransac_pool_ratio}, scene built in {t_scene:.2f} s")
    for name, _ in variants:
        _summary(name, rows[name])
    _times(t_render, c_render, t_orb, c_orb, t_ver, c_ver, variants[0][0], load0)
    sc = fe.scene
    print(f"scene tiles painted over the run: {len(sc.ground.tiles)} ground + {len(sc.detail.tiles)} detail "
          f"({(sc.ground.nbytes + sc.detail.nbytes) / 1e6:.1f} MB); painting a pose's new tiles (one pair ahead of its render): "
          f"{_ms(t_first)}")
    pol.print(f"{args.pairs} rendered pairs, gravity hints", 0.3)
    per_k = np.array(sizes) / np.maximum(np.array(nfeat), 1) * 1000
    print(f"payload: {np.mean(sizes):.0f} B per image ({np.mean(nfeat):.0f} features) = {np.median(per_k):.0f} B per 1000 features; "
          f"raw arrays {np.mean(raws):.0f} B; ratio raw/compressed {np.sum(raws) / np.sum(sizes):.2f}")


def _summary(name: str, rows: list) -> None:
    """Yield by true-overlap bin, accuracy of accepted edges and rejection reasons of one variant."""
    ov = np.array([r[0] for r in rows]); acc = np.array([r[1] for r in rows])
    er = np.array([r[2] for r in rows]); et = np.array([r[3] for r in rows])
    big = ov >= 0.3
    print(f"-- {name}")
    print(f"pairs with true overlap >= 30%: {big.sum()}; accepted {acc[big].sum()} -> yield {acc[big].mean() * 100:.1f}%  "
          f"(all pairs: {acc.sum()}/{len(acc)} accepted)")
    for lo, hi in ((0.0, 0.1), (0.1, 0.3), (0.3, 0.5), (0.5, 1.01)):
        sel = (ov >= lo) & (ov < hi)
        if sel.any():
            print(f"   overlap [{lo:.1f},{hi:.1f}): {sel.sum():4d} pairs, yield {acc[sel].mean() * 100:5.1f}%")
    ea, ta = er[acc], et[acc]
    if acc.any():
        print(f"accepted edges: {acc.sum()}; rotation error median {np.median(ea):.3f} deg, p90 {np.percentile(ea, 90):.3f}, "
              f"max {ea.max():.2f}; > 5 deg: {(ea > 5).sum()} ({(ea > 5).mean() * 100:.2f}%)")
        print(f"                translation-direction error median {np.median(ta):.3f} deg, p90 {np.percentile(ta, 90):.3f}, "
              f"max {ta.max():.2f}")
        print(f"   models: E {sum(1 for r in rows if r[1] and r[4] == 'E')}, H {sum(1 for r in rows if r[1] and r[4] == 'H')}")
        _calibration([r for r in rows if r[1]])
    reasons: dict[str, int] = {}
    for r in rows:
        if not r[1] and r[0] >= 0.3:
            key = r[4].split(":")[0].split(" ")[-1] if "<" not in r[4] else r[4].split(" ", 1)[1]
            reasons[key] = reasons.get(key, 0) + 1
    if reasons:
        print(f"   rejections among overlap >= 30%: {reasons}")


def _calibration(acc_rows: list) -> None:
    """Fit-covariance sigmas (verify.pose_sigmas) against the actual errors of accepted edges.

    A calibrated per-axis sigma gives an angle error with RMS sqrt(3) sigma (rotation) and
    sqrt(2) sigma (direction); the printed ratios are RMS(error / (sqrt(k) sigma))."""
    er = np.array([r[2] for r in acc_rows]); et = np.array([r[3] for r in acc_rows])
    sr = np.array([r[5] for r in acc_rows]); sd = np.array([r[6] for r in acc_rows])
    zr, zd = er / (np.sqrt(3) * sr), et / (np.sqrt(2) * sd)
    print(f"   fit sigmas: rotation median {np.median(sr):.3f} deg/axis, direction median {np.median(sd):.3f} deg/axis; "
          f"RMS(err/predicted) rotation {np.sqrt(np.mean(zr**2)):.2f} (median {np.median(zr):.2f}), "
          f"direction {np.sqrt(np.mean(zd**2)):.2f} (median {np.median(zd):.2f})")


def _times(t_render: list, c_render: list, t_orb: list, c_orb: list, t_ver: list, c_ver: list, ver_name: str,
           load0: float) -> None:
    print(f"times (wall; CPU time of this process in brackets; stages interleaved per pair; load average "
          f"{load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} cores; cv2 threads "
          f"{cv2.getNumThreads()}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; "
          f"verification: {ver_name}):")
    print(f"render 960x540:          {_ms(t_render)}   [CPU median {np.median(c_render) * 1e3:.1f} ms]")
    print(f"ORB extraction:          {_ms(t_orb)}   [CPU median {np.median(c_orb) * 1e3:.1f} ms]")
    print(f"matching+verification:   {_ms(t_ver)}   [CPU median {np.median(c_ver) * 1e3:.1f} ms]")


class FormationViews:
    """One seed of a scenario's formation as its UAVs see it: camera, true poses, radio neighbours,
    and each UAV's ORB features with its depth buffer (ground truth for the modes below)."""

    def __init__(self, path: str, seed: int) -> None:
        from uavrel.scenario import load_scenario
        from uavrel.sensors.suite import camera_of
        from uavrel.world.truth import World
        s = load_scenario(path, [f"seed={seed}"])
        self.cam, world, cv = camera_of(s), World(s), s.sensors.common_view
        fe = RenderedFrontEnd(self.cam, cv.rendered, s.seed, n_features=cv.n_features)
        self.poses, self.comm = world.poses(0), world.comm_neighbours(0)
        self.features, self.depth = {}, {}
        for i in sorted(self.poses):
            img, self.depth[i] = fe.render(i, self.poses[i], 0, with_depth=True)
            self.features[i] = fe.extractor.extract(img)

    def seen_by(self, i: int, j: int, uv: np.ndarray) -> np.ndarray:
        """Which of i's pixels ``uv`` j sees (:func:`seen_in`)."""
        return seen_in(self.cam, self.poses[i], self.depth[i], uv, self.poses[j], self.depth[j])


def bench_shared(args: argparse.Namespace) -> None:
    """For every UAV of the scenario's formations, the fraction of its ORB features that at least one
    of its radio neighbours sees (ground truth, occlusion-checked): the most a policy that sends a
    broadcast Init_cmd's features only where some neighbour could share them could leave out."""
    fractions = []
    for seed in range(1, args.scenario_seeds + 1):
        v = FormationViews(args.scenario, seed)
        for i, f in v.features.items():
            uv = f.keypoints_px.astype(float)
            shared = np.zeros(len(uv), dtype=bool)
            for j in sorted(v.comm[i]):
                shared |= v.seen_by(i, j, uv)
            fractions.append(float(shared.mean()) if len(uv) else 1.0)
        print(f"seed {seed}: {len(v.poses)} UAVs, {np.mean([len(v.comm[i]) for i in v.poses]):.1f} radio neighbours each",
              flush=True)
    f = np.array(fractions)
    print(f"== {args.scenario}, seeds 1-{args.scenario_seeds}: fraction of a UAV's features that some radio neighbour "
          f"sees: median {np.median(f):.4f}, mean {f.mean():.4f}, min {f.min():.4f}; a broadcast Init_cmd that left the "
          f"rest out would be {1 / f.mean():.3f}x smaller at most")


def bench_descriptor_entropy(args: argparse.Namespace) -> None:
    """How far any coding of ORB descriptors, conditioned on earlier ones, could shrink them.

    Per image of the scenario's UAVs (seed 1..N): LZMA of the descriptor block; the sum of the 256
    bits' marginal entropies (an ideal coder of independent bits with this image's statistics);
    and an optimistic bound for coding each descriptor against the nearest one sent before it in
    wire order (row-sorted, as the codecs send them): the index of that reference, the Hamming
    distance d (8 bits), and 256 H(d / 256) bits for the residual, or 256 bits raw where that is
    less. The bound leaves out what such a coder's model would cost, so a real coder does worse."""
    import lzma

    def h2(q: np.ndarray) -> np.ndarray:
        q = np.clip(q, 1e-12, 1 - 1e-12)
        return -(q * np.log2(q) + (1 - q) * np.log2(1 - q))

    raw, lz, marginal, nearest = [], [], [], []
    for seed in range(1, args.scenario_seeds + 1):
        for f in FormationViews(args.scenario, seed).features.values():
            order = np.lexsort((f.keypoints_px[:, 0], f.keypoints_px[:, 1]))
            d = np.ascontiguousarray(f.descriptors[order], dtype=np.uint8)
            bits = np.unpackbits(d, axis=1).astype(np.float32)
            n = len(d)
            raw.append(32 * n)
            lz.append(len(lzma.compress(d.tobytes(), preset=9 | lzma.PRESET_EXTREME)))
            marginal.append(h2(bits.mean(axis=0)).sum() / 8 * n)
            s_pm = 2 * bits - 1
            dist = (256 - s_pm @ s_pm.T) / 2                     # Hamming distances, exact
            cost = 256.0
            for k in range(1, n):
                dk = dist[k, :k].min()
                cost += min(256.0, np.log2(k) + 8 + 256 * h2(np.array(dk / 256)))
            nearest.append(cost / 8)
    raw_b = np.sum(raw)
    print(f"== {args.scenario}, seeds 1-{args.scenario_seeds}, {len(raw)} images, {raw_b / len(raw):.0f} descriptor bytes each:")
    for name, b in (("lzma (preset 9e)", lz), ("marginal bit entropies", marginal),
                    ("nearest earlier descriptor (optimistic bound)", nearest)):
        print(f"  {name:46s} {np.sum(b) / len(b):8.0f} B  ({raw_b / np.sum(b):.3f}x smaller)")


def _kmajority(S: np.ndarray, k: int, rng: np.random.Generator, iterations: int = 8) -> np.ndarray:
    """k-majority clustering of ±1 descriptors (n, 256): centres (k, 256), each the bitwise majority
    of its members (the binary k-means of vocabulary trees such as DBoW2's)."""
    C = S[rng.choice(len(S), size=min(k, len(S)), replace=False)].copy()
    for _ in range(iterations):
        lab = np.argmax(S @ C.T, axis=1)
        for c in range(len(C)):
            if (lab == c).any():
                C[c] = np.where(S[lab == c].sum(axis=0) >= 0, 1.0, -1.0)
    return C


class VocabularyTree:
    """A hierarchical k-majority vocabulary of ORB descriptors; a word at level L is the path of
    the L nearest centres from the root (L log2 k bits), a node with fewer than 2k training
    descriptors being a leaf."""

    def __init__(self, S: np.ndarray, k: int, depth: int, rng: np.random.Generator) -> None:
        self.k, self.nodes = k, {}
        stack = [((), S)]
        while stack:
            path, X = stack.pop()
            if len(path) == depth or len(X) < 2 * k:
                continue
            C = self.nodes[path] = _kmajority(X, k, rng)
            lab = np.argmax(X @ C.T, axis=1)
            stack += [(path + (c,), X[lab == c]) for c in range(len(C))]

    def words(self, S: np.ndarray, level: int) -> np.ndarray:
        """Each descriptor's word at ``level`` (a leaf above it: the leaf's word)."""
        word = np.zeros(len(S), dtype=np.int64)
        groups = {(): np.arange(len(S))}
        for _ in range(level):
            nxt = {}
            for path, idx in groups.items():
                C = self.nodes.get(path)
                if C is None:
                    nxt[path + (-1,)] = idx
                    continue
                lab = np.argmax(S[idx] @ C.T, axis=1)
                nxt.update({path + (int(c),): idx[lab == c] for c in np.unique(lab)})
            groups = nxt
        for path, idx in groups.items():
            code = 0
            for c in path:
                code = code * (self.k + 1) + c + 1
            word[idx] = code
        return word


def bench_vocabulary(args: argparse.Namespace) -> None:
    """Could a binary vocabulary stand in for the descriptors on the wire? Sending a word id per
    feature (L log2 k bits) instead of 256 bits, two UAVs could only pair features whose words are
    equal. A vocabulary tree (k 16, up to 4 levels) is trained on the views of seeds 2..N+1; on 60
    radio-neighbour pairs of seed 1 it counts, against ground-truth correspondences (i's feature
    reprojected by its depth within 2 px of one of j's), how many of i's correspondable features
    have a partner with the same word, and what pairing the features whose word is unique in both
    images finds, beside today's matcher (every bit, Lowe's ratio) and beside words made of as
    many of the descriptor's own tests (the first of the learned order)."""
    from collections import Counter

    from uavrel.vision.bitorder import LEARNED
    from uavrel.vision.verify import _signs, match

    rng = np.random.default_rng(args.seed)
    train = np.concatenate([f.descriptors for seed in range(2, args.scenario_seeds + 2)
                            for f in FormationViews(args.scenario, seed).features.values()])
    tree = VocabularyTree(_signs(train), 16, 4, rng)
    v = FormationViews(args.scenario, 1)
    cam, poses = v.cam, v.poses

    def correspondences(i: int, j: int) -> set[tuple[int, int]]:
        uv = v.features[i].keypoints_px.astype(float)
        uvj = reproject(cam, poses[i], v.depth[i], uv, poses[j])[0]
        d2 = ((uvj[:, None, :] - v.features[j].keypoints_px[None, :, :].astype(float)) ** 2).sum(-1)
        a, b = np.nonzero((d2 <= 4.0) & v.seen_by(i, j, uv)[:, None])
        return set(zip(a.tolist(), b.tolist()))

    pool = [(i, j) for i in sorted(v.comm) for j in sorted(v.comm[i]) if i < j]
    rows: dict[str, list] = {"today (256 bits)": []}
    for q in rng.choice(len(pool), size=min(60, len(pool)), replace=False):
        i, j = pool[q]
        truth = correspondences(i, j)
        fi, fj = v.features[i], v.features[j]
        matchable = {a for a, _ in truth}
        found = {tuple(m) for m in match(fi, fj).tolist()}
        rows["today (256 bits)"].append((len(matchable), len(found), len(found & truth), np.nan))
        Si, Sj = _signs(fi.descriptors), _signs(fj.descriptors)
        bits_i, bits_j = np.unpackbits(fi.descriptors, axis=1, bitorder="little"), np.unpackbits(fj.descriptors, axis=1, bitorder="little")
        for L in range(1, 5):
            tests = list(LEARNED[: 4 * L])
            for name, (wi, wj) in ((f"words, level {L} ({4 * L} bits)", (tree.words(Si, L), tree.words(Sj, L))),
                                   (f"first {4 * L} learned tests", (np.packbits(bits_i[:, tests], axis=1, bitorder="little") @ (256 ** np.arange((4 * L + 7) // 8)),
                                                                     np.packbits(bits_j[:, tests], axis=1, bitorder="little") @ (256 ** np.arange((4 * L + 7) // 8))))):
                ci, cj = Counter(wi.tolist()), Counter(wj.tolist())
                at_j = {int(w): b for b, w in enumerate(wj) if cj[int(w)] == 1}
                found = {(a, at_j[int(w)]) for a, w in enumerate(wi) if ci[int(w)] == 1 and int(w) in at_j}
                same = len({a for a, b in truth if wi[a] == wj[b]})
                rows.setdefault(name, []).append((len(matchable), len(found), len(found & truth), same))
    print(f"== {args.scenario}: vocabulary trained on seeds 2-{args.scenario_seeds + 1} ({len(train)} descriptors, "
          f"{len(tree.nodes)} nodes); 60 radio-neighbour pairs of seed 1, medians per pair:")
    print(f"  {'':26s} {'correspondable':>14s} {'same word':>10s} {'pairs':>6s} {'true':>6s} {'precision':>9s}")
    for name, r in rows.items():
        a = np.array(r, dtype=float)
        same = "" if np.isnan(a[0, 3]) else f"{np.median(a[:, 3] / np.maximum(a[:, 0], 1)):.2f}"
        print(f"  {name:26s} {np.median(a[:, 0]):14.0f} {same:>10s} {np.median(a[:, 1]):6.0f} {np.median(a[:, 2]):6.0f} "
              f"{np.median(a[:, 2] / np.maximum(a[:, 1], 1)):9.2f}")


def bench_real(args: argparse.Namespace) -> None:
    print(f"== real photographs ({REAL}), N_c {args.real_features}, adjacent views")
    ext = OrbExtractor(args.real_features, oversample=1.5, fast_threshold=12)
    params = VerifyParams()
    worst = 0.0
    pol = PolicyRows(args.policies, CommonViewConfig(), args.policy_extra, args.asymmetric)
    for name, views in (("fountain-P11", strecha_set(REAL / "strecha-fountain-P11")),
                        ("Herz-Jesu-P8", strecha_set(REAL / "strecha-Herz-Jesu-P8")),
                        ("templeRing", middlebury_set(REAL / "middlebury-templeRing"))):
        feats = [ext.extract(cv2.imread(str(v.image), cv2.IMREAD_GRAYSCALE)) for v in views]
        er, et, rej, t_v = [], [], 0, []
        for a in range(len(views) - 1):
            vi, vj = views[a], views[a + 1]
            fi, fj = decode_features(encode_features(feats[a])), decode_features(encode_features(feats[a + 1]))
            t = time.perf_counter()
            res = estimate_relative_pose(fi, fj, vi.K, args.min_inliers, params=params)
            t_v.append(time.perf_counter() - t)
            R, d = relative_pose(vi, vj)
            pol.verify_pair(feats[a], feats[a + 1], vi.K, args.min_inliers, params, (R, d), 1.0)
            if res is None:
                rej += 1
                continue
            er.append(_rot_err(res.R_ci_cj, R)); et.append(_angle_between(res.t_dir_ci, d))
            if args.verbose:
                print(f"   {name} {a}-{a + 1}: rot {er[-1]:.3f} t {et[-1]:.3f} inliers {res.inliers}/{res.matches} {res.model}")
        worst = max([worst] + er)
        print(f"{name:13s}: {len(views) - 1} pairs, accepted {len(er)}, rejected {rej}; rotation error median "
              f"{np.median(er) if er else np.nan:.3f} deg, max {max(er) if er else np.nan:.3f}; translation-direction "
              f"median {np.median(et) if et else np.nan:.3f} deg, max {max(et) if et else np.nan:.3f}; verify {_ms(t_v)}")
    print(f"largest rotation error of any accepted real edge: {worst:.3f} deg")
    pol.print(f"real photographs, {len(pol.rows[next(iter(pol.cfgs))])} adjacent pairs, N_c {args.real_features}", None)


def bench_agent(args: argparse.Namespace) -> None:
    """What one swarm agent pays for its own view: scene build, first render (painting its tiles), a
    render with the tiles cached, ORB; peak RSS above this interpreter's baseline (imports done)."""
    import resource

    def rss_mb() -> float:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    cfg = RenderedConfig(n_features=args.features, cv_threads=args.cv_threads)
    cam = Camera(args.fx, args.fx, 480.0, 270.0, 960, 540, mounting(args.pitch_down))
    from uavrel.vision.scene import build_scene
    T = Pose(R_from_ypr(0.7, 0.0, 0.0), np.array([35.0, -60.0, 120.0]))
    base = rss_mb()
    t0 = time.perf_counter()
    scene = build_scene(cfg, args.seed)
    t_build = time.perf_counter() - t0
    fe = RenderedFrontEnd(cam, cfg, args.seed, scene=scene)
    t0 = time.perf_counter()
    fe.render(1, T, 0)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    img = fe.render(1, T, 1)
    t_render = time.perf_counter() - t0
    t0 = time.perf_counter()
    f = fe.extractor.extract(img)
    t_orb = time.perf_counter() - t0
    print(f"== one agent's view (fx {args.fx}, pitch down {args.pitch_down} deg, 120 m, seed {args.seed}): scene build "
          f"{t_build:.3f} s; first render (paints {len(scene.ground.tiles)} ground + {len(scene.detail.tiles)} detail "
          f"tiles, {(scene.ground.nbytes + scene.detail.nbytes) / 1e6:.1f} MB) {t_first:.3f} s; render {t_render * 1e3:.1f} ms; "
          f"ORB {t_orb * 1e3:.1f} ms ({len(f)} features)")
    print(f"peak RSS {rss_mb():.0f} MB, {rss_mb() - base:.0f} MB above the interpreter with uavrel, numpy and cv2 "
          f"imported ({base:.0f} MB)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--fx", type=float, default=480.0)
    ap.add_argument("--pitch-down", type=float, default=30.0)
    ap.add_argument("--features", type=int, default=1000)
    ap.add_argument("--real-features", type=int, default=3000)
    ap.add_argument("--min-inliers", type=int, default=15)
    ap.add_argument("--ratio", type=float, default=RenderedConfig().ratio, help="Lowe ratio of the rendered pairs")
    ap.add_argument("--pool-ratio", type=float, default=RenderedConfig().ransac_pool_ratio,
                    help="Lowe ratio below which matches feed RANSAC's hypotheses")
    ap.add_argument("--scenario", help="draw the pairs from this scenario's formations (radio neighbours) and camera")
    ap.add_argument("--scenario-seeds", type=int, default=10, help="with --scenario: formations of seeds 1..N")
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--gravity", choices=("both", "on", "off"), default="both",
                    help="verify with up-vector hints (true attitude + 0.5 deg noise), without, or both (timed: the first)")
    ap.add_argument("--skip-rendered", action="store_true")
    ap.add_argument("--cv-threads", type=int, default=RenderedConfig().cv_threads,
                    help="cv2.setNumThreads (default: RenderedConfig.cv_threads, what each UAV agent's front end sets)")
    ap.add_argument("--agent-memory", action="store_true",
                    help="only: scene build, render and ORB of one UAV view with its peak RSS (run it alone, fx 220 as in the scenarios)")
    ap.add_argument("--policies", default=",".join(POLICIES),
                    help="comma-separated sending policies to compare (tools/_policies.py; the first is the reference)")
    ap.add_argument("--policy", action="append", default=[], metavar="NAME=budget:N,bits:K,step:S,coder:C",
                    help="an extra sending policy (repeatable), on top of today's")
    ap.add_argument("--asymmetric", action="store_true",
                    help="beside each lossy policy, a row 'NAME >': the pair's first UAV matches its own full "
                         "feature set (every feature, full keypoint precision, the sent descriptor tests) against "
                         "the second's sent set")
    ap.add_argument("--shared-views", action="store_true",
                    help="only (needs --scenario): the fraction of each UAV's features that some radio neighbour sees, "
                         "ground truth; what sending only shareable features could save on a broadcast Init_cmd")
    ap.add_argument("--descriptor-entropy", action="store_true",
                    help="only (needs --scenario): how much coding descriptors against earlier ones could save at best")
    ap.add_argument("--vocabulary", action="store_true",
                    help="only (needs --scenario): could word ids of a vocabulary tree (trained on seeds "
                         "2..N+1) stand in for descriptors? same-word correspondences on seed 1's pairs")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args()
    keys = {"budget": "feature_budget", "bits": "descriptor_bits", "step": "keypoint_step_px", "coder": "feature_coder",
            "order": "descriptor_bit_order"}
    args.policies = [p for p in args.policies.split(",") if p]
    args.policy_extra = {}
    for spec in args.policy:
        name, _, body = spec.partition("=")
        upd = dict(POLICIES["today"])
        for kv in filter(None, body.split(",")):
            k, _, v = kv.partition(":")
            upd[keys[k]] = v if k in ("coder", "order") else (float(v) if k == "step" else int(v))
        args.policy_extra[name] = upd
        args.policies.append(name)
    cv2.setNumThreads(args.cv_threads)
    if args.agent_memory:
        bench_agent(args)
        return
    for flag, bench in (("shared_views", bench_shared), ("descriptor_entropy", bench_descriptor_entropy),
                         ("vocabulary", bench_vocabulary)):
        if getattr(args, flag):
            if not args.scenario:
                ap.error(f"--{flag.replace('_', '-')} needs --scenario")
            bench(args)
            return
    if not args.skip_rendered:
        bench_rendered(args)
    if not args.skip_real:
        bench_real(args)


if __name__ == "__main__":
    main()
