"""The stress function (2018 paper eq. 1) and weighted SMACOF (stress majorisation).

Stress is the sum over measured pairs of (||p_i - p_j|| - d_ij)^2, metres squared. SMACOF
(BASELINES.md 4.4) minimises a weighted stress by Guttman transforms X <- V^+ B(X) X; the
stress never increases. Pairs without a measurement have weight 0, which is why the
unweighted SMACOF of scikit-learn cannot be used.
"""

from __future__ import annotations

import numpy as np


def stress(X: np.ndarray, edges: np.ndarray, d: np.ndarray,
           w: np.ndarray | None = None) -> float:
    """Eq. 1 (optionally weighted): sum_e w_e (||x_i - x_j|| - d_e)^2."""
    if len(edges) == 0:
        return 0.0
    r = np.linalg.norm(X[edges[:, 0]] - X[edges[:, 1]], axis=1) - d
    return float(np.sum(r * r) if w is None else np.sum(w * r * r))


def smacof(X0: np.ndarray, edges: np.ndarray, d: np.ndarray, w: np.ndarray | None = None,
           max_iter: int = 300, rel_tol: float = 1e-9) -> tuple[np.ndarray, int]:
    """Weighted SMACOF from ``X0`` on the measured ``edges`` (local indices 0..k-1).

    Returns (X, iterations). Stops when the relative stress decrease falls below
    ``rel_tol`` or after ``max_iter`` Guttman transforms. Components of the graph that are
    not connected keep their relative placement from ``X0`` (V^+ acts per component).
    Dense k x k matrices: local components and the benchmark graphs are small (k <= 400).
    """
    X = np.array(X0, dtype=float)
    k = len(X)
    if len(edges) == 0 or k < 2:
        return X, 0
    w = np.ones(len(edges)) if w is None else np.asarray(w, dtype=float)
    a, b = edges[:, 0], edges[:, 1]
    W = np.zeros((k, k))
    W[a, b] = W[b, a] = w
    WD = np.zeros((k, k))
    WD[a, b] = WD[b, a] = w * d
    V = -W.copy()
    V[np.diag_indices(k)] = W.sum(axis=1)
    J = np.ones((k, k)) / k
    Vp = np.linalg.pinv(V + J) - J
    centroid = X.mean(axis=0)
    diag = np.diag_indices(k)
    # buffers of the iteration (same operations as the plain expressions, no temporaries)
    Dx = np.empty((k, k))
    T = np.empty((k, k))
    B = np.empty((k, k))
    pos = np.empty((k, k), dtype=bool)

    def dists(Y: np.ndarray) -> None:
        """Dx <- sqrt(max(|y_i|^2 + |y_j|^2 - 2 y_i.y_j, 0))."""
        G = Y @ Y.T
        sq = np.diag(G)
        np.add(sq[:, None], sq[None, :], out=Dx)
        np.multiply(G, 2, out=T)
        np.subtract(Dx, T, out=Dx)
        np.maximum(Dx, 0.0, out=Dx)
        np.sqrt(Dx, out=Dx)

    def sigma() -> float:
        r = Dx[a, b] - d
        return float(np.sum(w * r * r))

    dists(X)
    s_old = sigma()
    it = 0
    for it in range(1, max_iter + 1):
        # B = -(WD / Dx where Dx > 1e-12, else 0), diagonal = minus the row sums
        np.greater(Dx, 1e-12, out=pos)
        B.fill(0.0)
        np.divide(WD, Dx, out=B, where=pos)
        np.negative(B, out=B)
        B[diag] = 0.0
        B[diag] = -B.sum(axis=1)
        X = Vp @ (B @ X)
        X += centroid - X.mean(axis=0)
        dists(X)
        s_new = sigma()
        if s_old <= 1e-18 or (s_old - s_new) <= rel_tol * s_old:
            break
        s_old = s_new
    return X, it


def smacof_batch(X0s: list[np.ndarray], edges: list[np.ndarray], ds: list[np.ndarray],
                 max_iter: int = 50, rel_tol: float = 1e-7) -> list[np.ndarray]:
    """Unit-weight SMACOF on many small components at once (patches and LMCCs).

    Same Guttman iteration and the same per-component stop rule as :func:`smacof`
    (relative stress decrease below ``rel_tol``, or ``max_iter``), but the components are
    padded to a common size and updated together, so the cost is a few batched matrix
    products per iteration instead of a Python loop over components. A component that has
    converged is frozen (its later updates are discarded), so each result equals what
    :func:`smacof` returns for it alone, up to round-off.
    """
    K = len(X0s)
    out: list[np.ndarray] = [np.array(X, dtype=float) for X in X0s]
    if K == 0:
        return out
    order = sorted(range(K), key=lambda c: len(X0s[c]))
    # buckets of similar size bound the padding waste
    buckets: list[list[int]] = []
    for c in order:
        if buckets and len(X0s[c]) <= 1.5 * len(X0s[buckets[-1][0]]) + 2:
            buckets[-1].append(c)
        else:
            buckets.append([c])
    for bucket in buckets:
        _smacof_bucket(bucket, X0s, edges, ds, out, max_iter, rel_tol)
    return out


def _smacof_bucket(idx: list[int], X0s, edges, ds, out, max_iter: int, rel_tol: float) -> None:
    """One bucket of :func:`smacof_batch`: its components padded to the bucket's largest size.

    Cost: the (components x k x k) arrays of a bucket are a few hundred kilobytes, so a
    temporary per elementwise step is a fresh allocation (mmap and page faults) that costs
    more than the arithmetic; the iteration therefore works in buffers allocated once, with
    the same elementwise operations in the same order (the numbers are those of the plain
    expressions: W d / ||x_i - x_j|| where the distance exceeds 1e-12, the Guttman transform
    V^+ (B X), the stress over every k x k block)."""
    B_ = len(idx)
    k = max(len(X0s[c]) for c in idx)
    W = np.zeros((B_, k, k))
    WD = np.zeros((B_, k, k))
    Vp = np.zeros((B_, k, k))
    X = np.zeros((B_, k, 3))
    mask = np.zeros((B_, k))
    by_size: dict[int, list[int]] = {}
    for r, c in enumerate(idx):
        kc = len(X0s[c])
        X[r, :kc] = X0s[c]
        mask[r, :kc] = 1.0
        e = edges[c]
        if len(e) == 0 or kc < 2:
            continue
        a, b = e[:, 0], e[:, 1]
        W[r, a, b] = W[r, b, a] = 1.0
        WD[r, a, b] = WD[r, b, a] = ds[c]
        by_size.setdefault(kc, []).append(r)
    # V^+ = pinv(V + J) - J per component (V the Laplacian of W, J = 11^T / k), stacked by size:
    # the stacked pinv runs the same SVD and cut-off per matrix as one call each
    for kc, rs in by_size.items():
        V = -W[rs, :kc, :kc]
        d = np.arange(kc)
        V[:, d, d] = W[rs, :kc, :kc].sum(axis=2)
        J = np.ones((kc, kc)) / kc
        Vp[rs, :kc, :kc] = np.linalg.pinv(V + J) - J
    count = mask.sum(axis=1)
    centroid = X.sum(axis=1) / np.maximum(count, 1)[:, None]
    active = np.array([len(edges[c]) > 0 and len(X0s[c]) >= 2 for c in idx])
    iu = np.arange(k)
    G = np.empty((B_, k, k))         # Gram matrices, then scratch
    T = np.empty((B_, k, k))         # scratch
    Bm = np.empty((B_, k, k))
    pos = np.empty((B_, k, k), dtype=bool)
    Dx = np.empty((B_, k, k))
    Dn = np.empty((B_, k, k))
    BX = np.empty((B_, k, 3))
    Xn = np.empty((B_, k, 3))

    def dists(Y: np.ndarray, D: np.ndarray) -> None:
        """D <- sqrt(max(|y_i|^2 + |y_j|^2 - 2 y_i.y_j, 0)), in place. 2 y_i.y_j is formed as
        y_i.(2 y_j) and |y_i|^2 as half its diagonal: scaling by 2 is exact in floating point."""
        np.matmul(Y, 2.0 * np.transpose(Y, (0, 2, 1)), out=G)
        sq = 0.5 * G[:, iu, iu]
        np.add(sq[:, :, None], sq[:, None, :], out=D)
        np.subtract(D, G, out=D)
        np.maximum(D, 0.0, out=D)
        np.sqrt(D, out=D)

    def sigma(D: np.ndarray) -> np.ndarray:
        """0.5 sum over the block of (W D - WD)^2: each measured pair once."""
        np.multiply(W, D, out=T)
        np.subtract(T, WD, out=T)
        np.multiply(T, T, out=T)
        return 0.5 * np.sum(T, axis=(1, 2))

    dists(X, Dx)
    s_old = sigma(Dx)
    act3 = active[:, None, None]
    mWD = -WD
    for _ in range(max_iter):
        if not active.any():
            break
        # B = -(WD / Dx where Dx > 1e-12, else 0) = (-WD) / Dx, else -0.0; diagonal = minus
        # the row sums
        np.greater(Dx, 1e-12, out=pos)
        Bm.fill(-0.0)
        np.divide(mWD, Dx, out=Bm, where=pos)
        Bm[:, iu, iu] = -Bm.sum(axis=2)
        np.matmul(Bm, X, out=BX)
        np.matmul(Vp, BX, out=Xn)
        Xn += (centroid - Xn.sum(axis=1) / np.maximum(count, 1)[:, None])[:, None, :]
        Xn *= mask[:, :, None]
        dists(Xn, Dn)
        s_new = sigma(Dn)
        np.copyto(X, Xn, where=act3)
        if active.all():
            Dx, Dn = Dn, Dx
        else:
            np.copyto(Dx, Dn, where=act3)
        done = (s_old <= 1e-18) | ((s_old - s_new) <= rel_tol * s_old)
        s_old = np.where(active, s_new, s_old)
        active &= ~done
    for r, c in enumerate(idx):
        out[c] = X[r, :len(X0s[c])].copy()
