"""How much virtual time ASAPP's step rule needs to come within 1 % of f*, in its zero-delay limit.

The event emulation of ``uavrel pgo --scheme asapp`` (uavrel/baselines/asapp.py) costs a few CPU
seconds per virtual second on the larger graphs (docs/BASELINES.md), and parking-garage needs
460 virtual seconds with 5 robots and well over 1000 with 10. This tool
runs the limit that emulation approaches when messages take no time: every pose takes the same
Riemannian gradient step (step ``--step``, polar retraction, no preconditioner, rank ``--rank``,
default 5 as in the ASAPP experiments, lifted by the same lifting matrix) at the clock rate ``--rate``, all at once (each robot's Poisson clock ticks ``rate`` times a second on
average; here exactly, in lockstep). It starts from the same DGS start (50 + 50 sweeps, unit
weights, the split into ``--robots``), and every ``--check`` virtual seconds rounds the poses
and scores them by the SE-Sync objective, until within ``--target`` of f* or ``--max-s``.

Before the runs it prints, per file, the smallest nonzero eigenvalue lambda_2 of the
translation-weighted graph Laplacian ``L_tau`` (the Hessian of dpgo's cost in the positions with
the rotations held): under gradient flow at ``rate x step`` a translation mode of eigenvalue mu
loses cost as ``exp(-2 rate step mu t)``, so ``1 / (2 rate step lambda_2)`` is the time constant of
the slowest such mode, a scale for how slowly the far end of the gap closes.

``--precondition`` runs the same limit of the labelled variant ``asapp-preconditioned`` of
uavrel/baselines/asapp.py (positions preconditioned by each robot's block of the position
Laplacian, step ``--precondition-step``; rotations as above).

It is not ASAPP (no delay, no asynchrony, no packets); it shows how far the published step rule
is from the optimum after a given virtual time. Its trace beside an event run's ``detail.history``
(``uavrel pgo FILE --scheme asapp --json``) shows how close the limit is.

    python tools/asapp_horizon.py --files parking-garage.g2o --robots 5 --max-s 120
"""

from __future__ import annotations

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads(force=True)

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

from uavrel.baselines.asapp import (PRECONDITIONER_SHIFT, apply_gradient_operator, gradient_operator,  # noqa: E402
                                    lifting_matrix, polar, round_poses, tangent)
from uavrel.baselines.dgs import DgsParams, run_dgs  # noqa: E402
from uavrel.baselines.pgo import ASAPP_INIT  # noqa: E402
from uavrel.baselines.posegraph import PoseGraph, contiguous_split, from_g2o, sesync_cost  # noqa: E402
from uavrel.graph.g2o import read_g2o  # noqa: E402

DATA = Path("/work/shared/data/g2o")
F_STAR = {"sphere2500.g2o": 1.687e3, "parking-garage.g2o": 1.263e0, "smallGrid3D.g2o": 1.02540e3}


class Lockstep:
    """Every pose's Riemannian gradient step at once: the step of uavrel/baselines/asapp.py
    (``_Robot.step``: dpgo's cost by the same gradient operator, tangent projection on St(3, r),
    polar retraction) over the whole graph."""

    def __init__(self, pg: PoseGraph, R: np.ndarray, t: np.ndarray) -> None:
        self.pg = pg
        self.G = gradient_operator(pg.i, pg.j, pg.n, pg.n, pg.kappa, pg.tau, pg.R, pg.t)
        self.Y, self.p = R.copy(), t.copy()     # (n, r, 3) and (n, r): lifted by the caller
        self.pre: spla.SuperLU | None = None

    def gradient(self) -> tuple[np.ndarray, np.ndarray]:
        return apply_gradient_operator(self.G, self.Y, self.p)

    def precondition(self, owner: np.ndarray, shift: float = PRECONDITIONER_SHIFT) -> None:
        """The variant's position preconditioner for every robot at once: the tau-weighted Laplacian
        without the entries between poses of different robots (the union of the robots' blocks
        ``L_aa`` of ``_Robot.factor_preconditioner``), plus ``shift I``, factored once."""
        pg = self.pg
        same = owner[pg.i] == owner[pg.j]
        W = sp.coo_matrix((pg.tau[same], (pg.i[same], pg.j[same])), shape=(pg.n, pg.n))
        deg = np.bincount(pg.i, pg.tau, pg.n) + np.bincount(pg.j, pg.tau, pg.n)
        L = sp.diags(deg + shift) - W - W.T
        self.pre = spla.splu(L.tocsc())

    def step(self, gamma: float, gamma_p: float = 0.0) -> None:
        gY, gp = self.gradient()
        self.Y = polar(self.Y - gamma * tangent(self.Y, gY))
        if self.pre is not None:
            self.p = self.p - gamma_p * self.pre.solve(gp)
        else:
            self.p = self.p - gamma * gp


def translation_lambda2(pg) -> float:
    """lambda_2 of the tau-weighted graph Laplacian (shift-invert Lanczos near 0)."""
    W = sp.coo_matrix((pg.tau, (pg.i, pg.j)), shape=(pg.n, pg.n))
    W = (W + W.T).tocsr()
    L = (sp.diags(np.asarray(W.sum(1)).ravel()) - W).tocsc()
    vals = spla.eigsh(L + 1e-9 * sp.identity(pg.n), k=3, sigma=-1e-6, which="LM", return_eigenvectors=False)
    return float(sorted(vals)[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", nargs="+", default=["parking-garage.g2o", "sphere2500.g2o"])
    ap.add_argument("--robots", nargs="+", type=int, default=[5, 10])
    ap.add_argument("--step", type=float, default=5e-4)
    ap.add_argument("--rate", type=float, default=1000.0, help="steps per virtual second")
    ap.add_argument("--rank", type=int, default=5, help="relaxation rank r (5: the ASAPP experiments; 3: O(3))")
    ap.add_argument("--seed", type=int, default=0, help="lifting matrix (uavrel pgo's --seed)")
    ap.add_argument("--precondition", action="store_true", help="the labelled variant asapp-preconditioned: "
                    "positions step --precondition-step along each robot's (L_aa + 0.1 I)^-1 g")
    ap.add_argument("--precondition-step", type=float, default=0.2)
    ap.add_argument("--target", type=float, default=0.01, help="relative gap to f* that counts as reached")
    ap.add_argument("--check", type=float, default=0.5, help="virtual seconds between scorings")
    ap.add_argument("--max-s", type=float, default=120.0, help="virtual seconds at most")
    a = ap.parse_args()
    for name in a.files:
        pg = from_g2o(read_g2o(DATA / name))
        f_star = F_STAR[name]
        lam2 = translation_lambda2(pg)
        print(f"{name}: lambda_2(L_tau) {lam2:.4g}; slowest translation mode's cost time constant "
              f"1 / (2 x {a.rate:g} x {a.step:g} x lambda_2) = {1 / (2 * a.rate * a.step * lam2):.3g} s", flush=True)
        for k in a.robots:
            w0 = time.perf_counter()
            d = run_dgs(pg, contiguous_split(pg.n, k), DgsParams(ASAPP_INIT, ASAPP_INIT, "unit"))
            L = lifting_matrix(a.rank, a.seed)
            split = contiguous_split(pg.n, k)
            everyone = Lockstep(pg, np.einsum("ra,nab->nrb", L, d.R), d.t @ L.T)
            if a.precondition:
                everyone.precondition(split.owner)
            per_check = int(round(a.check * a.rate))
            steps, trace = 0, []
            gap = sesync_cost(pg, d.R, d.t) / f_star - 1
            trace.append((0.0, gap))
            while gap > a.target and steps < a.max_s * a.rate:
                for _ in range(per_check):
                    everyone.step(a.step, a.precondition_step)
                steps += per_check
                R, t = round_poses(everyone.Y, everyone.p)
                gap = sesync_cost(pg, R, t) / f_star - 1
                trace.append((steps / a.rate, gap))
            reached = gap <= a.target
            show = trace[:: max(1, len(trace) // 12)] + ([trace[-1]] if len(trace) % max(1, len(trace) // 12) else [])
            label = f"asapp-preconditioned (positions {a.precondition_step:g})" if a.precondition else "asapp"
            print(f"{name} K {k} {label} rank {a.rank} step {a.step:g} rate {a.rate:g}: start {trace[0][1]:+.2%}; "
                  + ("reached" if reached else "NOT reached") + f" {a.target:.0%} of f* "
                  + (f"after {steps / a.rate:g} s" if reached else f"in {a.max_s:g} s (gap {gap:+.2%})")
                  + f" = {steps} steps per pose; wall {time.perf_counter() - w0:.0f} s", flush=True)
            print("    gap after s: " + ", ".join(f"{s:g}: {g:+.2%}" for s, g in show), flush=True)


if __name__ == "__main__":
    main()
