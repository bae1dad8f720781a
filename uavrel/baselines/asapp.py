"""ASAPP: asynchronous stochastic parallel pose-graph optimisation (Tian et al. 2020;
BASELINES.md section 2), emulated on seeded Poisson clocks in virtual time.

Every robot ``a`` holds ``X_p = [Y_p, p_p]`` for its poses, ``Y_p`` in the Stiefel manifold
St(3, r) (``r x 3``, orthonormal columns) and ``p_p`` in R^r: the rank-restricted relaxation of
BASELINES.md 2.1. The default rank is r = 5, the rank of the ASAPP experiments (the authors'
ASAPP-era multithread example in dpgo sets ``r = 5``, and so does the mesa harness); r = 3 is
SO(3) relaxed to O(3). It also holds the newest copies it received of its neighbours' separator
poses. Its clock ticks as a Poisson process of rate ``rate_hz``; at each tick it takes one
Riemannian gradient step of size ``step`` on dpgo's cost ``1/2 sum kappa ||Y_j - Y_i R_ij||^2 +
tau ||p_j - p_i - Y_i t_ij||^2`` over its own poses (the neighbours' possibly stale copies fixed),
retracts ``Y`` onto St(3, r) by the polar factor, and sends each neighbour robot the poses it
references (``r x 4`` floats each). A message arrives ``delay_ms`` later, or is lost with
probability ``loss``; a receiver keeps only the newest copy by send time, so a lost message is a
stale neighbour. The start (DGS's rotations and translations) is lifted by one fixed ``r x 3``
matrix with orthonormal columns shared by all robots (dpgo's lifting matrix), drawn from the seed.

The published step is the plain Riemannian gradient (no preconditioner, constant step). With
``precondition`` (a labelled variant beyond the ASAPP paper) the positions instead step
``precondition_step`` (0.2, the step dpgo_ros gives its preconditioned RGD) along their gradient
preconditioned by ``(L_aa + 0.1 I)^-1``, the position block of the robot's own poses in the
connection Laplacian (after dpgo's RGD preconditioner ``(Q_aa + 0.1 I)^-1``, BASELINES.md 2.2,
restricted to positions: :meth:`_Robot.factor_preconditioner` says why); the rotations keep the
published step. Its cost per tick is one sparse solve with a factor computed once per robot.

The emulation is one global event queue (wakes and deliveries, BASELINES.md 2.4 option 1): given
the seed it is exact and repeatable, and runs at any speed. It stops at ``duration_s`` of virtual
time, after ``max_updates`` updates if that is set, or when a monitor (not part of ASAPP; it sends no packets)
sees every robot's last gradient norm at most ``grad_tol``, or, with ``target_cost`` set, every
``check_s`` of virtual time scores the rounded poses and stops once their SE-Sync cost is at most
``target_cost`` (a measuring device: it tells when a run first comes within a gap of f*).

Rounding (2.5): for r > 3 the stacked ``[Y_1 ... Y_n]`` is projected onto its top three left
singular vectors (``R_p = U_3^T Y_p``, ``t_p = U_3^T p_p``); then, if more than half of the blocks
have det < 0, every pose is reflected, and each block is projected onto SO(3).
"""

from __future__ import annotations

import heapq
import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

import scipy.sparse as sp
import scipy.sparse.linalg as spla

from uavrel.baselines.posegraph import PoseGraph, Split, sesync_cost
from uavrel.rng import rng_for

log = logging.getLogger(__name__)

#: Bytes of a message's header in the pose-graph emulation (source, send time, count).
HEADER_BYTES = 24
#: Diagonal shift of the variant's preconditioner ``(Q_aa + shift I)^-1`` (dpgo's value).
PRECONDITIONER_SHIFT = 0.1
#: :func:`polar`: largest entry of ``X^T X - I`` its iterations start from, the entry they stop at
#: (a few units of rounding), and how many they may take before the eigendecomposition does it.
POLAR_NEAR, POLAR_TOL, POLAR_ITERATIONS = 0.1, 1e-14, 8
_I3 = np.eye(3)


@dataclass(frozen=True)
class AsappParams:
    """BASELINES.md section 8: step 5e-4 and rate 1000 Hz as in the 2023 paper, no preconditioner,
    rank 5 as in the ASAPP experiments."""

    step: float = 5e-4
    rate_hz: float = 1000.0
    rank: int = 5                      # r of St(3, r); 3: O(3)
    precondition: bool = False         # the labelled variant (module docstring)
    precondition_step: float = 0.2     # its position step (dpgo_ros's preconditioned RGD step)
    target_cost: float = 0.0           # monitor: stop once the rounded SE-Sync cost is at most this; 0: off
    check_s: float = 0.1               # monitor: virtual seconds between its scorings
    duration_s: float = 5.0            # virtual time budget
    max_updates: int = 0               # all robots together; 0: no cap (duration_s bounds the run)
    grad_tol: float = 0.0              # monitor's stopping rule; 0: off
    delay_ms: float = 1.0              # constant one-way delay of a message
    loss: float = 0.0                  # probability that a message is lost
    bitrate_bps: float = 2.0e6         # air time added to the delay (bytes x 8 / bitrate)
    seed: int = 0

    def __post_init__(self) -> None:
        bad = [f"{name} {val!r} ({rule})" for name, val, ok, rule in (
            ("step", self.step, self.step > 0, "need > 0"),
            ("rate_hz", self.rate_hz, self.rate_hz > 0, "need > 0"),
            ("duration_s", self.duration_s, self.duration_s > 0, "need > 0"),
            ("max_updates", self.max_updates, self.max_updates >= 0, "need >= 0 (0: no cap)"),
            ("loss", self.loss, 0 <= self.loss < 1, "need 0 <= loss < 1"),
            ("rank", self.rank, self.rank >= 3, "need >= 3"),
            ("check_s", self.check_s, self.check_s > 0, "need > 0"),
            ("target_cost", self.target_cost, self.target_cost >= 0, "need >= 0")) if not ok]
        if bad:
            raise ValueError("; ".join(bad))

    @property
    def variant(self) -> str:
        """``asapp`` (the published step) or ``asapp-preconditioned`` (ours)."""
        return "asapp-preconditioned" if self.precondition else "asapp"


@dataclass
class AsappResult:
    R: np.ndarray                      # (n, 3, 3) rounded rotations
    t: np.ndarray                      # (n, 3)
    updates: list[int]                 # per robot
    sent: list[int]                    # messages sent per robot
    sent_bytes: list[int]
    lost: int
    virtual_time_s: float
    stop: str                          # "duration" | "max_updates" | "grad_tol" | "target"
    max_lipschitz: float               # largest lambda_max of a robot's diagonal block (dpgo's 1/2 cost)
    #: (virtual s, dpgo cost of the relaxed poses, SE-Sync cost of the rounded poses) samples
    history: list[tuple[float, float, float]] = field(default_factory=list)
    #: monitor's scorings with ``target_cost``: (virtual s, SE-Sync cost, mean updates, messages)
    checks: list[tuple[float, float, float, int]] = field(default_factory=list)


class _Robot:
    """One robot's variables, the copies of its neighbours' poses, and its edges."""

    def __init__(self, pg: PoseGraph, split: Split, a: int, Y: np.ndarray, p: np.ndarray) -> None:
        self.own = split.poses(a)
        touch = (split.owner[pg.i] == a) | (split.owner[pg.j] == a)
        self.e = np.flatnonzero(touch)
        ends = np.unique(np.concatenate([pg.i[self.e], pg.j[self.e]]))
        ghosts = ends[split.owner[ends] != a]
        self.vars = np.concatenate([self.own, ghosts])          # local index -> pose
        loc = {int(v): k for k, v in enumerate(self.vars)}
        self.li = np.array([loc[int(v)] for v in pg.i[self.e]], dtype=np.int64)
        self.lj = np.array([loc[int(v)] for v in pg.j[self.e]], dtype=np.int64)
        self.no = len(self.own)
        self.Y = Y[self.vars].copy()
        self.p = p[self.vars].copy()
        self.Rm, self.tm = pg.R[self.e], pg.t[self.e]
        self.k, self.tau = pg.kappa[self.e], pg.tau[self.e]
        self.loc = loc
        self.grad_norm = float("inf")
        self.pre: spla.SuperLU | None = None
        self.G = gradient_operator(self.li, self.lj, self.no, len(self.vars), self.k, self.tau, self.Rm, self.tm)

    def factor_preconditioner(self, shift: float = PRECONDITIONER_SHIFT) -> None:
        """Factor ``L_aa + shift I``: the position block of this robot's own poses in the connection
        Laplacian, the tau-weighted graph Laplacian of its edges (an edge to a neighbour adds only
        to the diagonal). It is where the slow modes of the plain step are (the graph Laplacian's
        small eigenvalues, docs/BASELINES.md); the rotation block is not preconditioned: with weak
        rotation weights (parking-garage's kappa goes down to 2e-9) a preconditioned rotation step
        is amplified along nearly free directions where the Riemannian Hessian is indefinite, and
        the cost rises."""
        own_i, own_j = self.li < self.no, self.lj < self.no
        both = own_i & own_j
        rows = np.concatenate([self.li[own_i], self.lj[own_j], self.li[both], self.lj[both]])
        cols = np.concatenate([self.li[own_i], self.lj[own_j], self.lj[both], self.li[both]])
        vals = np.concatenate([self.tau[own_i], self.tau[own_j], -self.tau[both], -self.tau[both]])
        L = sp.coo_matrix((vals, (rows, cols)), shape=(self.no, self.no)).tocsc()
        self.pre = spla.splu((L + shift * sp.identity(self.no, format="csc")).tocsc())

    def gradient(self) -> tuple[np.ndarray, np.ndarray]:
        """Euclidean gradient of dpgo's cost over the own poses (BASELINES.md 2.1): the cost is
        quadratic, so the gradient is one product of :func:`gradient_operator` with the stacked poses."""
        return apply_gradient_operator(self.G, self.Y, self.p)

    def step(self, gamma: float, gamma_p: float = 0.0) -> None:
        """One Riemannian gradient step on (St(3, r) x R^r)^own, polar retraction; with a factored
        preconditioner the positions instead step ``gamma_p`` along ``(L_aa + shift I)^-1`` times
        their gradient."""
        gY, gp = self.gradient()
        Y = self.Y[: self.no]
        rY = tangent(Y, gY)
        self.grad_norm = float(np.sqrt(np.sum(rY * rY) + np.sum(gp * gp)))
        self.Y[: self.no] = polar(Y - gamma * rY)
        if self.pre is not None:
            self.p[: self.no] -= gamma_p * self.pre.solve(gp)
        else:
            self.p[: self.no] -= gamma * gp

    def lipschitz(self) -> float:
        """lambda_max of this robot's diagonal block of Q (dpgo's 1/2 convention), by power iteration
        on the own-pose Hessian of the gradient map (which is linear)."""
        Y0, p0 = self.Y.copy(), self.p.copy()
        rng = np.random.default_rng(0)
        vY = rng.standard_normal(Y0[: self.no].shape); vp = rng.standard_normal(p0[: self.no].shape)
        lam = 0.0
        for _ in range(30):
            nrm = np.sqrt(np.sum(vY * vY) + np.sum(vp * vp))
            vY, vp = vY / nrm, vp / nrm
            self.Y[:] = 0.0; self.p[:] = 0.0
            self.Y[: self.no], self.p[: self.no] = vY, vp
            gY, gp = self.gradient()
            lam = float(np.sum(gY * vY) + np.sum(gp * vp))
            vY, vp = gY, gp
        self.Y, self.p = Y0, p0
        return lam


def gradient_operator(li: np.ndarray, lj: np.ndarray, n_rows: int, n_cols: int, kappa: np.ndarray,
                      tau: np.ndarray, R: np.ndarray, t: np.ndarray) -> sp.csr_matrix:
    """The gradient of dpgo's cost as one sparse matrix, for :func:`apply_gradient_operator`.

    With ``X_k = [Y_k, p_k]`` (``r x 4``) an edge's terms are ``kappa ||X_j A - X_i B||^2`` and
    ``tau ||X_j e - X_i c||^2`` (``A = [I; 0]``, ``B = [R; 0]``, ``e = [0; 1]``, ``c = [t; 1]``), so
    the gradient over pose ``i`` is ``sum_k X_k Q_ki`` with the 4 x 4 blocks ``Q_ii += kappa BB^T +
    tau cc^T``, ``Q_jj += kappa AA^T + tau ee^T``, ``Q_ji -= kappa AB^T + tau ec^T`` and its transpose
    ``Q_ij``: the connection Laplacian. The matrix holds ``Q^T``'s block rows of the poses ``< n_rows``
    (edge endpoints are local indices ``li``, ``lj`` into ``n_cols`` poses), acting on the stacked
    ``X_k^T``. One product replaces the per-edge terms and their sums onto the poses."""
    m = len(li)
    c = np.concatenate([t, np.ones((m, 1))], axis=1)
    Qii = tau[:, None, None] * c[:, :, None] * c[:, None, :]
    Qii[:, :3, :3] += kappa[:, None, None] * _I3
    Qjj = np.zeros((m, 4, 4))
    Qjj[:, :3, :3] = kappa[:, None, None] * _I3
    Qjj[:, 3, 3] = tau
    Mji = np.zeros((m, 4, 4))                       # kappa AB^T + tau ec^T
    Mji[:, :3, :3] = kappa[:, None, None] * R.transpose(0, 2, 1)
    Mji[:, 3, :] = tau[:, None] * c
    a, b = np.meshgrid(np.arange(4), np.arange(4), indexing="ij")
    rows, cols, vals = [], [], []
    for bi, bj, block, keep in ((li, li, Qii, li < n_rows), (li, lj, -Mji.transpose(0, 2, 1), li < n_rows),
                                (lj, lj, Qjj, lj < n_rows), (lj, li, -Mji, lj < n_rows)):
        rows.append((4 * bi[keep, None, None] + a).ravel())
        cols.append((4 * bj[keep, None, None] + b).ravel())
        vals.append(block[keep].ravel())
    G = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(4 * n_rows, 4 * n_cols))
    G.sum_duplicates()
    return G


def apply_gradient_operator(G: sp.csr_matrix, Y: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(grad_Y, grad_p)`` of the first ``G.shape[0] / 4`` poses, from :func:`gradient_operator`
    and all poses ``Y`` (``n x r x 3``), ``p`` (``n x r``)."""
    XT = np.concatenate([Y.transpose(0, 2, 1), p[:, None, :]], axis=1).reshape(-1, Y.shape[1])
    g = (G @ XT).reshape(G.shape[0] // 4, 4, -1)
    return g[:, :3, :].transpose(0, 2, 1), g[:, 3, :]


def polar(X: np.ndarray) -> np.ndarray:
    """The polar factor ``X (X^T X)^-1/2`` of each ``r x 3`` block (the closest matrix with
    orthonormal columns, ``U V^T`` of its thin SVD).

    A gradient step moves a block off St(3, r) by about (step x gradient)^2, so the factor is
    found by Newton--Schulz iterations ``X <- X - X (X^T X - I) / 2`` (quadratic convergence),
    stopped once ``X^T X`` is the identity to rounding (usually after two or three), at a half
    to a third of the cost of a 3 x 3 eigendecomposition per block. Blocks further off (``X^T X`` more than
    0.1 from the identity anywhere), or still off after :data:`POLAR_ITERATIONS`, take the
    eigendecomposition."""
    D = X.transpose(0, 2, 1) @ X - _I3
    if np.abs(D).max() <= POLAR_NEAR:
        Z = X
        for _ in range(POLAR_ITERATIONS):
            if np.abs(D).max() <= POLAR_TOL:
                return Z
            Z = Z - 0.5 * (Z @ D)
            D = Z.transpose(0, 2, 1) @ Z - _I3
    return _polar_eigh(X)


def _polar_eigh(X: np.ndarray) -> np.ndarray:
    """The polar factor by a 3 x 3 eigendecomposition of ``X^T X`` per block."""
    w, V = np.linalg.eigh(np.einsum("nab,nac->nbc", X, X))
    return X @ (V * (1.0 / np.sqrt(w))[:, None, :]) @ V.transpose(0, 2, 1)


def tangent(Y: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Projection onto the tangent space of St(3, r) at each ``Y``: ``G - Y sym(Y^T G)``."""
    S = Y.transpose(0, 2, 1) @ G
    return G - Y @ (0.5 * (S + S.transpose(0, 2, 1)))


def lifting_matrix(rank: int, seed: int) -> np.ndarray:
    """A fixed ``rank x 3`` matrix with orthonormal columns (dpgo's lifting matrix), drawn from the
    seed as dpgo draws it at random (the identity for rank 3)."""
    if rank == 3:
        return np.eye(3)
    Qm, Rr = np.linalg.qr(rng_for(seed, "asapp-lift", 0).standard_normal((rank, 3)))
    return Qm * np.sign(np.diag(Rr))[None, :]


def dpgo_cost(pg: PoseGraph, Y: np.ndarray, p: np.ndarray) -> float:
    """dpgo's cost (half the SE-Sync objective) of relaxed poses."""
    Yi = Y[pg.i]
    ER = Y[pg.j] - Yi @ pg.R
    et = p[pg.j] - p[pg.i] - np.einsum("mab,mb->ma", Yi, pg.t)
    return 0.5 * float(pg.kappa @ np.einsum("mab,mab->m", ER, ER) + pg.tau @ np.einsum("ma,ma->m", et, et))


def round_poses(Y: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For rank r > 3 project onto the top three left singular vectors of ``[Y_1 ... Y_n]``; then
    reflect everything if most blocks have det < 0, and project each block onto SO(3)."""
    if Y.shape[1] > 3:
        w, V = np.linalg.eigh(np.einsum("nab,ncb->ac", Y, Y))      # [Y_1 ... Y_n] [Y_1 ... Y_n]^T
        U3 = V[:, np.argsort(w)[::-1][:3]]
        Y, p = np.einsum("ra,nrb->nab", U3, Y), p @ U3
    if np.sum(np.linalg.det(Y) < 0) > len(Y) / 2:
        F = np.diag([1.0, 1.0, -1.0])
        Y, p = F @ Y, p @ F
    U, _, Vt = np.linalg.svd(Y)
    d = np.sign(np.linalg.det(U @ Vt))
    U[:, :, 2] *= d[:, None]
    return U @ Vt, p


def run_asapp(pg: PoseGraph, split: Split, R0: np.ndarray, t0: np.ndarray,
              params: AsappParams = AsappParams(), samples: int = 20,
              on_check: Callable[[float, float], None] | None = None) -> AsappResult:
    """ASAPP from the start ``(R0, t0)`` (BASELINES.md 2.5: DGS's output), lifted to rank
    ``params.rank``. ``on_check(virtual s, SE-Sync cost)`` is called at each of the monitor's
    scorings, which it turns on (every ``check_s``) even without a target: a long run's progress."""
    K = split.robots
    L = lifting_matrix(params.rank, params.seed)
    Y0, p0 = np.einsum("ra,nab->nrb", L, R0), t0 @ L.T
    robots = [_Robot(pg, split, a, Y0, p0) for a in range(K)]
    nbrs = split.neighbours(pg)
    refs = {(a, b): split.referenced(pg, a, b) for a in range(K) for b in nbrs[a]}
    # local indices of the poses a sends b: in a's variables, and where b keeps its copies
    at_sender = {ab: np.array([robots[ab[0]].loc[int(v)] for v in poses], dtype=np.int64) for ab, poses in refs.items()}
    at_receiver = {ab: np.array([robots[ab[1]].loc[int(v)] for v in poses], dtype=np.int64) for ab, poses in refs.items()}
    # send time of the copies b holds from a: a pose is sent only by its owner, always to the same
    # robots, so the copies of one message's poses are always equally new (a stale message is dropped)
    copied = {ab: -1.0 for ab in refs}
    send_to = [sorted(nbrs[a]) for a in range(K)]
    lip = max(r.lipschitz() for r in robots)
    if params.precondition:
        for r in robots:
            r.factor_preconditioner()
        if params.precondition_step > 1.0:
            log.warning("preconditioned position step %.3g > 1 (a Newton step of the own block): may diverge",
                        params.precondition_step)
    if params.step * lip > 1.0:
        log.warning("ASAPP step %.3g x largest block Lipschitz constant %.3g = %.3g > 1: may diverge",
                    params.step, lip, params.step * lip)
    floats_per_pose = 4 * params.rank
    clocks = [rng_for(params.seed, "asapp-clock", a) for a in range(K)]
    loss_rng = rng_for(params.seed, "asapp-loss", 0)
    queue: list[tuple[float, int, int, int, object]] = []    # (time, seq, kind 0 wake / 1 deliver, robot, data)
    seq = 0
    for a in range(K):
        heapq.heappush(queue, (clocks[a].exponential(1.0 / params.rate_hz), seq, 0, a, None)); seq += 1
    updates, sent, sent_bytes = [0] * K, [0] * K, [0] * K
    lost, total, now, stop = 0, 0, 0.0, "duration"
    history: list[tuple[float, float, float]] = []
    checks: list[tuple[float, float, float, int]] = []
    next_sample = 0.0
    next_check = params.check_s if params.target_cost > 0 or on_check else float("inf")
    while queue:
        now, _, kind, a, data = heapq.heappop(queue)
        if now > params.duration_s:
            now, stop = params.duration_s, "duration"
            break
        if now >= next_check:
            f = _scored(pg, robots)
            checks.append((next_check, f, float(np.mean(updates)), sum(sent)))
            if on_check:
                on_check(next_check, f)
            next_check += params.check_s
            if params.target_cost > 0 and f <= params.target_cost:
                now, stop = checks[-1][0], "target"
                break
        r = robots[a]
        if kind == 1:
            send_t, src, Y, p = data
            if send_t > copied[(src, a)]:
                idx = at_receiver[(src, a)]
                r.Y[idx], r.p[idx] = Y, p
                copied[(src, a)] = send_t
            continue
        r.step(params.step, params.precondition_step)
        updates[a] += 1
        total += 1
        for b in send_to[a]:
            li = at_sender[(a, b)]
            n_bytes = HEADER_BYTES + 8 * floats_per_pose * len(li)
            sent[a] += 1
            sent_bytes[a] += n_bytes
            if params.loss and loss_rng.random() < params.loss:
                lost += 1
                continue
            arrive = now + 1e-3 * (params.delay_ms + n_bytes * 8e3 / params.bitrate_bps)
            heapq.heappush(queue, (arrive, seq, 1, b, (now, a, r.Y[li], r.p[li]))); seq += 1
        heapq.heappush(queue, (now + clocks[a].exponential(1.0 / params.rate_hz), seq, 0, a, None)); seq += 1
        if samples and now >= next_sample:
            Y, p = _gather(pg, robots)
            history.append((now, dpgo_cost(pg, Y, p), sesync_cost(pg, *round_poses(Y, p))))
            next_sample += params.duration_s / samples
        if params.max_updates and total >= params.max_updates:
            stop = "max_updates"
            break
        if params.grad_tol > 0 and all(x.grad_norm <= params.grad_tol for x in robots):
            stop = "grad_tol"
            break
    Y, p = _gather(pg, robots)
    R, t = round_poses(Y, p)
    return AsappResult(R, t, updates, sent, sent_bytes, lost, now, stop, lip, history, checks)


def _scored(pg: PoseGraph, robots: list[_Robot]) -> float:
    """The monitor's score: SE-Sync cost of the rounded current poses."""
    Y, p = _gather(pg, robots)
    return sesync_cost(pg, *round_poses(Y, p))


def _gather(pg: PoseGraph, robots: list[_Robot]) -> tuple[np.ndarray, np.ndarray]:
    r = robots[0].Y.shape[1]
    Y = np.zeros((pg.n, r, 3)); p = np.zeros((pg.n, r))
    for rb in robots:
        Y[rb.own], p[rb.own] = rb.Y[: rb.no], rb.p[: rb.no]
    return Y, p
