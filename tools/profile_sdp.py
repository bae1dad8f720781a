"""Where the SDP baseline's time goes (``uavrel.formation.sdp``, the cost of the 2018 tables), and
what building the same conic problem directly for Clarabel would save.

Per solve, on the graphs the 2018 benchmark solves (static topologies of Fig. 7, the largest
component of each tracking slot of Tables III-IV), the tool times with ``time.process_time``
(this process's CPU, every solver thread included, so other load on the machine does not count):

- ``sdp()`` as the benchmarks call it (:mod:`uavrel.formation.sdp_ipm`, falling back on Clarabel);
- the program through cvxpy and Clarabel, in parts: building the cvxpy problem, cvxpy's compile to
  conic form (``get_problem_data``), Clarabel's interior-point solve of that conic form
  (``clarabel.solve``), the eigen read-out;
- the same L1 + spread program written straight into Clarabel's standard form (Gram matrix in
  svec form: upper triangle by columns, off-diagonal entries scaled by sqrt 2; the L1 term by
  epigraph variables t >= |q - d^2|);
- the structured solver alone (``structured``: rank-one constraints, facial reduction).

Every variant solves one convex program; the tool prints how far their answers are apart: the
objective at each returned Gram matrix relative to cvxpy's (an interior-point solver stops at a
relative gap of 1e-8, so two correct answers agree to about that), and the largest difference of
the read-out's inter-node distances (metres; alignment-free). On graphs where the program's objective
is nearly flat (sparse static graphs: the objective changes by 1e-9 while nodes move by centimetres)
two correct solvers stop at different points, and the distances differ by more than the objective does.

    python tools/profile_sdp.py                                    # static R = 40, 50, 75; tracking 45:5
    python tools/profile_sdp.py --static 40,50,75 --topologies 5 --tracking 45:5,55:1
    python tools/profile_sdp.py --static 50 --topologies 3 --tracking 45:5,55:1 --every 2

BLAS is pinned to one thread (as in the trial workers).
"""

from __future__ import annotations

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads(force=True)

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import clarabel  # noqa: E402
import cvxpy as cp  # noqa: E402
import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import dims_to_solver_cones  # noqa: E402

from uavrel.formation.generate import ExpandingConfig, motion_controls, rng_for, static_topology  # noqa: E402
from uavrel.formation.rangegraph import RangeGraph, measure_ranges  # noqa: E402
from uavrel.formation.sdp import SdpConfig, _selection, sdp  # noqa: E402
from uavrel.formation.sdp_ipm import solve_l1reg  # noqa: E402

LAM = SdpConfig().lam
SQRT2 = np.sqrt(2.0)


def readout(G: np.ndarray, scale: float) -> np.ndarray:
    """Top-3 eigenpairs of G, as sdp() reads them out (metres)."""
    vals, vecs = np.linalg.eigh((G + G.T) / 2)
    top = np.argsort(vals)[::-1][:3]
    return vecs[:, top] * np.sqrt(np.clip(vals[top], 0, None)) * scale


def objective(G: np.ndarray, g: RangeGraph, d2: np.ndarray) -> float:
    """The L1 + spread objective at G (units of the median range)."""
    i, j = g.edges[:, 0], g.edges[:, 1]
    q = G[i, i] + G[j, j] - 2 * G[i, j]
    return float(np.abs(q - d2).sum() - LAM / g.n * np.trace(G))


def cvxpy_parts(g: RangeGraph, threads: int | None) -> dict:
    """sdp()'s cvxpy path split into build / compile / solve / read-out."""
    n = g.n
    scale = float(np.median(g.d_m))
    d2 = (g.d_m / scale) ** 2
    t0 = time.process_time()
    G = cp.Variable((n, n), PSD=True)
    q = _selection(n, g.edges) @ cp.vec(G, order="F")
    prob = cp.Problem(cp.Minimize(cp.norm1(q - d2) - LAM / n * cp.trace(G)), [cp.sum(G) == 0])
    t1 = time.process_time()
    data, chain, inv = prob.get_problem_data(solver="CLARABEL", solver_opts={})
    t2 = time.process_time()
    s = clarabel.DefaultSettings()
    s.verbose = False
    if threads is not None:
        s.max_threads = threads
    nv = data["A"].shape[1]
    P = data.get("P", sp.csc_matrix((nv, nv)))
    sol = clarabel.DefaultSolver(sp.triu(P).tocsc(), data["c"], data["A"].tocsc(), data["b"],
                                 dims_to_solver_cones(data["dims"]), s).solve()
    t3 = time.process_time()
    with warnings.catch_warnings():
        # "Solution may be inaccurate": the status is printed instead
        warnings.filterwarnings("ignore", category=UserWarning)
        prob.unpack_results(sol, chain, inv)
    Gv = G.value
    X = readout(Gv, scale)
    t4 = time.process_time()
    return {"build": t1 - t0, "compile": t2 - t1, "solve": t3 - t2, "readout": t4 - t3,
            "G": Gv, "X": X, "status": str(sol.status), "d2": d2}


def direct(g: RangeGraph, threads: int | None) -> dict:
    """The same program in Clarabel's standard form: min q'x  s.t.  A x + s = b,  s in K."""
    n, m = g.n, g.m
    t0 = time.process_time()
    scale = float(np.median(g.d_m))
    d2 = (g.d_m / scale) ** 2
    N = n * (n + 1) // 2

    def idx(a: np.ndarray, b: np.ndarray) -> np.ndarray:      # svec index of (min, max)
        hi, lo = np.maximum(a, b), np.minimum(a, b)
        return hi * (hi + 1) // 2 + lo

    i, j = g.edges[:, 0], g.edges[:, 1]
    Q = sp.csr_matrix((np.concatenate([np.ones(2 * m), np.full(m, -SQRT2)]),
                       (np.tile(np.arange(m), 3), np.concatenate([idx(i, i), idx(j, j), idx(i, j)]))),
                      shape=(m, N))                       # q = Q svec(G)
    diag = idx(np.arange(n), np.arange(n))
    centre = np.full(N, SQRT2)
    centre[diag] = 1.0                                    # 1' G 1 = centre . svec(G)
    eye_m = sp.identity(m, format="csr")
    A = sp.vstack([sp.hstack([sp.csr_matrix(centre[None, :]), sp.csr_matrix((1, m))]),   # zero cone
                   sp.hstack([Q, -eye_m]), sp.hstack([-Q, -eye_m]),                       # |q - d2| <= t
                   sp.hstack([-sp.identity(N), sp.csr_matrix((N, m))])]).tocsc()          # G PSD
    b = np.concatenate([[0.0], d2, -d2, np.zeros(N)])
    c = np.concatenate([np.zeros(N), np.ones(m)])
    c[diag] = -LAM / n
    s = clarabel.DefaultSettings()
    s.verbose = False
    if threads is not None:
        s.max_threads = threads
    cones = [clarabel.ZeroConeT(1), clarabel.NonnegativeConeT(2 * m), clarabel.PSDTriangleConeT(n)]
    t1 = time.process_time()
    sol = clarabel.DefaultSolver(sp.csc_matrix((N + m, N + m)), c, A, b, cones, s).solve()
    t2 = time.process_time()
    x = np.asarray(sol.x)[:N]
    ii, jj = np.triu_indices(n)
    v = x[idx(ii, jj)] / np.where(ii == jj, 1.0, SQRT2)
    G = np.zeros((n, n))
    G[ii, jj] = v
    G[jj, ii] = v
    X = readout(G, scale)
    t3 = time.process_time()
    return {"build": t1 - t0, "compile": 0.0, "solve": t2 - t1, "readout": t3 - t2, "G": G, "X": X,
            "status": str(sol.status), "d2": d2}


def structured(g: RangeGraph) -> dict:
    """The program by :func:`uavrel.formation.sdp_ipm.solve_l1reg` (what ``sdp()`` runs first)."""
    t0 = time.process_time()
    scale = float(np.median(g.d_m))
    d2 = (g.d_m / scale) ** 2
    res = solve_l1reg(g.n, g.edges, d2, LAM / g.n)
    t1 = time.process_time()
    if res is None:                                     # not converged: sdp() would use Clarabel
        return {"build": 0.0, "compile": 0.0, "solve": t1 - t0, "readout": 0.0, "G": None, "X": None,
                "status": "not converged", "d2": d2}
    X = readout(res.G, scale)
    t2 = time.process_time()
    return {"build": 0.0, "compile": 0.0, "solve": t1 - t0, "readout": t2 - t1, "G": res.G, "X": X,
            "status": "Solved" if res.accurate else "AlmostSolved", "d2": d2}


def dist_diff(X: np.ndarray, Y: np.ndarray) -> float:
    DX = np.linalg.norm(X[:, None] - X[None], axis=2)
    DY = np.linalg.norm(Y[:, None] - Y[None], axis=2)
    return float(np.abs(DX - DY).max())


def graphs(static: list[float], topologies: int, tracking: list[tuple[float, float]],
           every: int) -> list[tuple[str, RangeGraph]]:
    out = []
    for R in static:
        for k in range(topologies):
            X = static_topology(50, (300.0, 100.0, 100.0), rng_for(2018, "static-topology", k))
            g = measure_ranges(X, R, 1.0, rng_for(2018, "static-ranges", int(R * 1000), 1000, k))
            out.append((f"static R{R:g}", g.induced(g.largest_component())))
    if tracking:
        traj, _ = motion_controls(ExpandingConfig(), rng_for(2018, "tracking-motion", 0))
        for R, sg in tracking:
            for t in range(0, len(traj), every):
                g = measure_ranges(traj[t], R, sg, rng_for(2018, "tracking-ranges", int(R * 1000),
                                                           int(sg * 1000), 0, t))
                sub = g.induced(g.largest_component())
                if sub.n >= 4 and sub.m > 0:
                    out.append((f"tracking R{R:g} s{sg:g}", sub))
    return out


VARIANTS = ("cvxpy", "direct", "structured")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--static", default="40,50,75", help="static radii at sigma 1 m ('' for none)")
    ap.add_argument("--topologies", type=int, default=2, help="static topologies per radius")
    ap.add_argument("--tracking", default="45:5", help="tracking R:sigma settings, run 0 ('' for none)")
    ap.add_argument("--every", type=int, default=5, help="every k-th tracking slot")
    a = ap.parse_args(argv)
    try:
        static = [float(r) for r in a.static.split(",") if r.strip()]
        tracking = [(float(p.split(":")[0]), float(p.split(":")[1])) for p in a.tracking.split(",") if p.strip()]
    except (ValueError, IndexError):
        print("profile_sdp: --static takes radii (40,50), --tracking R:sigma pairs (45:5)", file=sys.stderr)
        return 2
    if a.topologies < 1 or a.every < 1:
        print("profile_sdp: --topologies and --every must be at least 1", file=sys.stderr)
        return 2
    rows: dict[str, dict] = {}
    for label, g in graphs(static, a.topologies, tracking, a.every):
        r = rows.setdefault(label, {"solves": 0, "n": 0, "m": 0, "t": {}, "rel_obj": {}, "dD": {},
                                    "inaccurate": {}})
        t_sdp0 = time.process_time()
        sdp(g)
        t_sdp = time.process_time() - t_sdp0
        res = {"cvxpy": cvxpy_parts(g, None), "direct": direct(g, None), "structured": structured(g)}
        r["solves"] += 1
        r["n"] += g.n
        r["m"] += g.m
        r["t"].setdefault("sdp()", 0.0)
        r["t"]["sdp()"] += t_sdp
        f0 = objective(res["cvxpy"]["G"], g, res["cvxpy"]["d2"])
        for v in VARIANTS:
            for part in ("build", "compile", "solve", "readout"):
                r["t"].setdefault((v, part), 0.0)
                r["t"][(v, part)] += res[v][part]
            r["inaccurate"][v] = r["inaccurate"].get(v, 0) + (res[v]["status"] != "Solved")
            if res[v]["G"] is None:
                continue
            f = objective(res[v]["G"], g, res[v]["d2"])
            r["rel_obj"][v] = max(r["rel_obj"].get(v, 0.0), abs(f - f0) / max(abs(f0), 1e-12))
            r["dD"][v] = max(r["dD"].get(v, 0.0), dist_diff(res[v]["X"], res["cvxpy"]["X"]))
    print("CPU seconds (process_time, all solver threads) summed over the solves of each group; "
          "differences against the first row (cvxpy + Clarabel)\n")
    for label, r in rows.items():
        k = r["solves"]
        print(f"{label}: {k} solves, mean n {r['n'] / k:.1f} nodes, mean {r['m'] / k:.0f} ranges; "
              f"sdp() as the benchmarks call it {r['t']['sdp()']:.2f} s")
        print(f"  {'variant':<17}{'build':>8}{'compile':>9}{'solve':>8}{'read-out':>9}{'total':>8}"
              f"{'share solve':>12}{'max rel obj':>13}{'max |dD| m':>12}{'not Solved':>11}")
        for v in VARIANTS:
            t = {p: r["t"][(v, p)] for p in ("build", "compile", "solve", "readout")}
            tot = sum(t.values())
            print(f"  {v:<17}{t['build']:>8.2f}{t['compile']:>9.2f}{t['solve']:>8.2f}{t['readout']:>9.2f}"
                  f"{tot:>8.2f}{t['solve'] / max(tot, 1e-12):>12.0%}{r['rel_obj'][v]:>13.1e}{r['dD'][v]:>12.2e}"
                  f"{r['inaccurate'][v]:>11d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
