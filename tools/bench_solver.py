"""Benchmark of the factor-graph solver: local NBM / PBM solves and the centralized solve.

Prints, for each swarm size, the graph's edge counts, the median (and 90th percentile)
wall time of one warm-started local NBM and PBM solve over all nodes, and the centralized
solve time from a perturbed start (dense and sparse linear algebra side by side, which is
how DENSE_MAX_DOF was chosen). BLAS is pinned to one thread before numpy is imported.

    /tmp/venv/uav/bin/python tools/bench_solver.py                 # built-in generator, 20 and 100 UAVs
    /tmp/venv/uav/bin/python tools/bench_solver.py --scenario scenarios/paper-100.yaml

The built-in generator (used until scenario files exist, or with no --scenario): a sparse
random formation grown in a box (each new UAV 60-98 m from one of the last 8 placed, at least
``--min-sep-m`` (55 m) from all), range limit 100 m, ranges sigma 0.1 m, detections sigma 2 px on a forward camera
960x540 fx=fy=480, common views between range neighbours with similar headings (sigma_rot
1 deg, sigma_dir 2 deg). Local problems start at the centralized optimum (the warm start of
a converged iteration: 1-3 LM steps), PBM priors at the neighbours' optimum states with
sigmas 10 deg / 1 m.
"""

from __future__ import annotations

import os

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads(force=True)

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402

from uavrel.camera import Camera, mounting  # noqa: E402
from uavrel.graph.measurements import CommonView, Detection, MeasurementSet, PosePrior, Range  # noqa: E402
from uavrel.graph.problem import Problem, compile_problem  # noqa: E402
from uavrel.graph.solver import LMParams, solve  # noqa: E402
from uavrel.lie import Pose, R_from_ypr, so3_exp  # noqa: E402

LOCAL_PARAMS = LMParams(max_iterations=10, cost_rel_tol=1e-6)
CENTRAL_PARAMS = LMParams()
PRIOR_SIGMA_ROT_RAD = np.radians(10.0)
PRIOR_SIGMA_T_M = 1.0
ROOT = 1


@dataclass
class Graph:
    """A benchmark graph: ground truth, measurements and the camera."""

    name: str
    truth: dict[int, Pose]
    ms: MeasurementSet
    camera: Camera


# ----------------------------------------------------------------------------- graph sources


def generated_graph(n: int, seed: int, min_sep_m: float = 55.0) -> Graph:
    """The built-in sparse formation (module docstring)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, n, 0xB5]))
    camera = Camera(480.0, 480.0, 480.0, 270.0, 960, 540, mounting(pitch_down_deg=0.0))
    pos = [np.zeros(3)]
    while len(pos) < n:
        base = pos[int(rng.integers(max(0, len(pos) - 8), len(pos)))]
        d = rng.normal(size=3) * np.array([1.0, 1.0, 0.15])
        p = base + d / np.linalg.norm(d) * rng.uniform(60.0, 98.0)
        if min(np.linalg.norm(p - q) for q in pos) >= min_sep_m:
            pos.append(p)
    P = np.array(pos)
    D = np.linalg.norm(P[:, None] - P[None], axis=2)
    truth: dict[int, Pose] = {}
    for k in range(n):
        nb = np.flatnonzero((D[k] < 100.0) & (D[k] > 0))
        tgt = P[rng.choice(nb)] if len(nb) else P[k] + np.array([1.0, 0, 0])
        yaw = np.arctan2(*(tgt - P[k])[[1, 0]]) + rng.normal(0, np.radians(15))
        truth[k + 1] = Pose(R_from_ypr(yaw, rng.normal(0, 0.05), rng.normal(0, 0.05)), P[k])
    ms = MeasurementSet()
    ids = sorted(truth)
    for a, i in enumerate(ids):
        for j in ids[a + 1:]:
            d = D[i - 1, j - 1]
            if d <= 100.0:
                ms.ranges.append(Range(i, j, float(d + rng.normal(0, 0.1)), 0.1))
                yi = truth[i].R[:, 0]
                yj = truth[j].R[:, 0]
                if yi @ yj > np.cos(np.radians(90)):
                    dvec = truth[i].R.T @ (truth[j].t - truth[i].t)
                    tdir = so3_exp(rng.normal(0, np.radians(2.0), 3)) @ (dvec / np.linalg.norm(dvec))
                    Rij = truth[i].R.T @ truth[j].R @ so3_exp(rng.normal(0, np.radians(1.0), 3))
                    ms.common_views.append(CommonView(i, j, Rij, tdir, ms.ranges[-1].d_m, np.radians(1.0),
                                                      np.radians(2.0), 0.1, 40))
    for i in ids:
        for j in ids:
            if i != j and D[i - 1, j - 1] <= 100.0:
                p_c = camera.world_to_camera(truth[i], truth[j].t)
                if p_c[2] > 1.0:
                    uv = camera.project(p_c)
                    if camera.in_image(uv)[0]:
                        u = uv[0] + rng.normal(0, 2.0, 2)
                        ms.detections.append(Detection(i, j, (float(u[0]), float(u[1])), 2.0))
    return Graph(f"generated-{n} (min separation {min_sep_m:g} m)", truth, ms, camera)


def scenario_graph(path: str) -> Graph:
    """The period-0 truth and measurements of a scenario file (uavrel's world and sensors)."""
    from uavrel.scenario import load_scenario
    from uavrel.sensors.suite import SensorSuite

    scenario = load_scenario(path)
    suite = SensorSuite(scenario)
    ms, _ = suite.all_measurements(0)
    return Graph(path, suite.world.poses(0), ms, suite.camera)


# ----------------------------------------------------------------------------- problems


def neighbours(ms: MeasurementSet) -> dict[int, set[int]]:
    out: dict[int, set[int]] = {}
    for lst in (ms.ranges, ms.detections, ms.common_views):
        for m in lst:
            out.setdefault(m.i, set()).add(m.j)
            out.setdefault(m.j, set()).add(m.i)
    return out


def centralized_problem(g: Graph) -> Problem:
    ids = sorted(g.truth)
    return Problem(tuple(i for i in ids if i != ROOT), frozenset({ROOT}), g.ms, g.camera)


def local_problem(g: Graph, node: int, nb: set[int], model: str) -> Problem:
    """NBM: node free, neighbours fixed. PBM: node and neighbours free (root fixed when present),
    priors on the free neighbours, edges among the neighbours too."""
    ms = g.ms.touching(node, nb)
    if model == "nbm":
        if node == ROOT:
            return Problem((), frozenset(nb | {node}), ms, g.camera)
        return Problem((node,), frozenset(nb), ms, g.camera)
    among = g.ms.between(nb)
    ms = MeasurementSet(ms.ranges + among.ranges, ms.detections + among.detections,
                        ms.common_views + among.common_views)
    free = tuple(i for i in (node, *sorted(nb)) if i != ROOT)
    fixed = frozenset({ROOT} & (nb | {node}))
    return Problem(free, fixed, ms, g.camera, prior_ids=tuple(i for i in sorted(nb) if i != ROOT))


def perturbed(truth: dict[int, Pose], seed: int, rot_rad: float, t_m: float) -> dict[int, Pose]:
    rng = np.random.default_rng(seed)
    return {i: (T if i == ROOT else Pose(T.R @ so3_exp(rng.normal(0, rot_rad, 3)), T.t + rng.normal(0, t_m, 3)))
            for i, T in truth.items()}


# ----------------------------------------------------------------------------- timing


def _timed(fn, repeat: int) -> tuple[float, float, object]:
    """Best wall time and best CPU time (s) over ``repeat`` runs, and the last result.

    CPU time is what DESIGN.md's virtual clock charges a node (``time.compute: measured``; the
    default modelled clock is fitted to it, tools/calibrate_compute.py), and what stays
    meaningful when other processes load the host; wall time is printed beside it."""
    best_w, best_c, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best_w = min(best_w, time.perf_counter() - t0)
        best_c = min(best_c, time.process_time() - c0)
    return best_w, best_c, out


def bench_graph(g: Graph, repeat: int) -> None:
    c = g.ms.counts()
    n = len(g.truth)
    nbs = neighbours(g.ms)
    print(f"\n== {g.name}: {n} UAVs, {c['distance']} ranges, {c['detection']} detections, "
          f"{c['common_view']} common views; mean observation degree "
          f"{statistics.mean(len(v) for v in nbs.values()):.1f}")
    start = perturbed(g.truth, 7, np.radians(3.0), 0.5)
    central = centralized_problem(g)
    rows = []
    opt = None
    for label, dmax in (("dense", 10**9), ("sparse", 0)):
        t_c0 = time.perf_counter()
        cp = compile_problem(central, dense_max_dof=dmax)
        t_comp = time.perf_counter() - t_c0
        dt, dc, res = _timed(lambda: solve(cp, start, params=CENTRAL_PARAMS), repeat)
        rows.append((label, cp.dof, t_comp, dt, dc, res))
        opt = res
    for label, dof, t_comp, dt, dc, res in rows:
        print(f"centralized {label:6s}: dof {dof:4d}  compile {t_comp * 1e3:6.1f} ms  solve wall {dt * 1e3:7.1f} ms"
              f" cpu {dc * 1e3:7.1f} ms  iterations {res.iterations:2d}  cost {res.initial_cost:.4g} -> "
              f"{res.cost:.6g}  ({res.status})")
    at_opt = {**opt.states, ROOT: g.truth[ROOT]}
    for model in ("nbm", "pbm"):
        times, cpus, iters, comps, sizes = [], [], [], [], []
        for node in sorted(g.truth):
            nb = nbs.get(node, set())
            if not nb:
                continue
            p = local_problem(g, node, nb, model)
            if not p.free:
                continue
            t0 = time.perf_counter()
            cp = compile_problem(p)
            comps.append(time.perf_counter() - t0)
            priors = [PosePrior(i, at_opt[i], PRIOR_SIGMA_ROT_RAD, PRIOR_SIGMA_T_M) for i in p.prior_ids]
            dt, dc, res = _timed(lambda: solve(cp, at_opt, priors, LOCAL_PARAMS), repeat)
            times.append(dt)
            cpus.append(dc)
            iters.append(res.iterations)
            sizes.append((len(p.free), sum(p.measurements.counts().values())))
        t = np.array(times) * 1e3
        c = np.array(cpus) * 1e3
        print(f"local {model}: {len(t)} nodes, median {np.median([s[0] for s in sizes]):.0f} free poses"
              f" / {np.median([s[1] for s in sizes]):.0f} edges;  solve wall median {np.median(t):.2f} ms "
              f"p90 {np.percentile(t, 90):.2f} max {t.max():.2f};  cpu median {np.median(c):.2f} ms "
              f"p90 {np.percentile(c, 90):.2f};  iterations median {np.median(iters):.0f} max {max(iters)};  "
              f"compile median {np.median(comps) * 1e3:.2f} ms")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", action="append", default=[], help="scenario YAML (repeatable)")
    ap.add_argument("--sizes", default="20,100", help="UAV counts for the built-in generator")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--min-sep-m", type=float, default=55.0,
                    help="generator's minimum UAV separation (smaller = denser graph, larger PBM patches)")
    ap.add_argument("--repeat", type=int, default=3, help="timing repeats per solve (best is kept)")
    a = ap.parse_args(argv)
    print(f"BLAS threads pinned: OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}; "
          f"local params {LOCAL_PARAMS}; centralized params {CENTRAL_PARAMS}")
    try:
        graphs = [scenario_graph(p) for p in a.scenario] or [generated_graph(int(n), a.seed, a.min_sep_m) for n in a.sizes.split(",")]
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for g in graphs:
        bench_graph(g, a.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
