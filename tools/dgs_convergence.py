"""Why DGS with eta -> 0 does or does not reach the centralized two-stage estimate in its sweep cap.

For each file, robot count and weighting it prints:

* whether each stage's linear system, as the robots build it, is the centralized two-stage one
  (the split problem's matrix against the one-robot problem's: equal entries);
* the centralized solution by the normal equations (``linear_gs.direct_solve``, what
  ``dgs.two_stage`` uses) against a solve of the augmented system ``[[I, A], [A^T, 0]]`` (no
  squared condition number): their relative difference;
* the measured convergence of robot-block Gauss--Seidel (``linear_gs.block_gauss_seidel``, the
  code DGS runs) on each stage: the relative error to the direct solution after 20 sweeps (flagged
  initialisation) and after ``--sweeps`` more, the asymptotic rate per sweep from those two, and
  the sweeps that rate needs per factor 1e-6 of error, and the sweeps after which the error would be
  1e-6 at that rate (the projection for a stage that does not get there in the run). With ``--gamma G ...`` the same for the
  over-relaxed variant DSOR (relaxation G);
* with ``--spectrum``, the largest eigenvalues of the Gauss--Seidel sweep's map once every robot
  uses all its rows (``linear_gs.StationaryMap``'s ``F_S``): the asymptotic rate per sweep
  exactly, where the 300-sweep rate is that of the modes still alive at that point, and the
  sweeps per 1e-6 of the slowest mode.

Stage 2 is built at the centralized stage-1 rotations, so its rate is that of the system the
two-stage estimate solves.

    python tools/dgs_convergence.py --files smallGrid3D.g2o parking-garage.g2o --robots 5 --sweeps 300
"""

from __future__ import annotations

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads(force=True)

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

from uavrel.baselines import dgs  # noqa: E402
from uavrel.baselines.linear_gs import BlockProblem, GsParams, StationaryMap, block_gauss_seidel, direct_solve  # noqa: E402
from uavrel.baselines.posegraph import Split, contiguous_split, from_g2o  # noqa: E402
from uavrel.graph.g2o import read_g2o  # noqa: E402

DATA = Path("/work/shared/data/g2o")


def augmented_solve(P: BlockProblem) -> np.ndarray:
    """``min ||A x - B||`` through ``[[I, A], [A^T, 0]] [r; x] = [B; 0]`` (condition of A, not A^T A)."""
    A = P.A.tocsc()
    m, n = A.shape
    M = sp.bmat([[sp.identity(m), A], [A.T, None]], format="csc")
    rhs = np.vstack([P.B, np.zeros((n, P.B.shape[1]))])
    return spla.splu(M).solve(rhs)[m:]


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def gs_rate(P: BlockProblem, x0: np.ndarray, xs: np.ndarray, order: list[int], gamma: float, sweeps: int,
            prior: frozenset[int]) -> tuple[float, float, float]:
    """(error after 20 sweeps, error after 20 + ``sweeps``, rate per sweep between them)."""
    r = block_gauss_seidel(P, x0, order, GsParams(eta=0.0, max_sweeps=20, gamma=gamma), prior)
    e0 = rel(r.x, xs)
    r = block_gauss_seidel(P, r.x, order, GsParams(eta=0.0, max_sweeps=sweeps, gamma=gamma, flagged_init=False), prior)
    e1 = rel(r.x, xs)
    return e0, e1, (e1 / e0) ** (1.0 / sweeps) if e0 > 0 and e1 > 0 else 0.0


def sweep_spectrum(P: BlockProblem, order: list[int], top: int = 3) -> np.ndarray:
    """The ``top`` largest eigenvalues (by modulus) of the stationary sweep's map on the separators."""
    ev = np.linalg.eigvals(StationaryMap.every_row(P, order).F_S)
    return ev[np.argsort(-np.abs(ev))[:top]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", nargs="+", default=["smallGrid3D.g2o", "parking-garage.g2o", "sphere2500.g2o"])
    ap.add_argument("--robots", nargs="+", type=int, default=[5, 10])
    ap.add_argument("--weights", nargs="+", default=["unit", "information"])
    ap.add_argument("--sweeps", type=int, default=300)
    ap.add_argument("--gamma", nargs="*", type=float, default=[], help="also DSOR with these relaxations")
    ap.add_argument("--spectrum", action="store_true", help="also the sweep map's largest eigenvalues")
    a = ap.parse_args()
    for name in a.files:
        pg = from_g2o(read_g2o(DATA / name))
        one = Split(np.zeros(pg.n, dtype=np.int64), 1)
        for k in a.robots:
            split = contiguous_split(pg.n, k)
            nbrs = split.neighbours(pg)
            order, colours = dgs.colour_order(dgs.robot_order(split, nbrs, dgs.separator_counts(pg, split)), nbrs)
            prior = frozenset({int(split.owner[0])})
            for w in a.weights:
                t0 = time.perf_counter()
                P1 = dgs.rotation_problem(pg, split, w)
                same1 = (abs(P1.A - dgs.rotation_problem(pg, one, w).A)).max() == 0
                x1 = direct_solve(P1)
                Rhat = dgs.rotations_from(x1)
                P2 = dgs.pose_problem(pg, split, Rhat, w)
                same2 = (abs(P2.A - dgs.pose_problem(pg, one, Rhat, w).A)).max() == 0
                x2 = direct_solve(P2)
                print(f"{name} K {k} {w} ({len(set(colours.values()))} colours): systems equal to the centralized "
                      f"two-stage ones: stage 1 {same1}, stage 2 {same2}; normal equations vs augmented solve: "
                      f"stage 1 {rel(x1, augmented_solve(P1)):.1e}, stage 2 {rel(x2, augmented_solve(P2)):.1e}",
                      flush=True)
                for label, P, xs, x0 in (("rotation", P1, x1, np.tile(np.eye(3), (pg.n, 1))),
                                         ("pose", P2, x2, np.zeros((6 * pg.n, 1)))):
                    for g in [1.0, *a.gamma]:
                        e0, e1, rho = gs_rate(P, x0, xs, order, g, a.sweeps, prior)
                        need = math.log(1e-6) / math.log(rho) if 0 < rho < 1 else float("inf")
                        to_1e6 = (20 + a.sweeps + max(0.0, math.log(1e-6 / e1) / math.log(rho))
                                  if e1 > 1e-6 and 0 < rho < 1 else (float("inf") if e1 > 1e-6 else 0.0))
                        run = "DGS" if g == 1.0 else f"DSOR {g:g}"
                        print(f"    {label:8} {run:9} rel. error {e0:.1e} after 20 sweeps, {e1:.1e} after "
                              f"{20 + a.sweeps}; rate {rho:.6f} per sweep = {need:.3g} sweeps per 1e-6; "
                              + (f"error 1e-6 after {to_1e6:.3g} sweeps at that rate" if e1 > 1e-6
                                 else "error below 1e-6 already"), flush=True)
                    if a.spectrum:
                        ev = sweep_spectrum(P, order)
                        lam = float(abs(ev[0]))
                        print(f"    {label:8} sweep map's largest |eigenvalues| "
                              + ", ".join(f"1 - {1 - abs(e):.3g}" + ("" if abs(e.imag) < 1e-12 else " (complex)")
                                          for e in ev)
                              + f": {math.log(1e-6) / math.log(lam):.3g} sweeps per 1e-6 of the slowest mode", flush=True)
                print(f"    ({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
