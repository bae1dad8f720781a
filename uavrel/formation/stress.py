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

    def dists(Y: np.ndarray) -> np.ndarray:
        G = Y @ Y.T
        sq = np.diag(G)
        return np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2 * G, 0.0))

    def sigma(Dx: np.ndarray) -> float:
        r = Dx[a, b] - d
        return float(np.sum(w * r * r))

    Dx = dists(X)
    s_old = sigma(Dx)
    it = 0
    for it in range(1, max_iter + 1):
        with np.errstate(divide="ignore", invalid="ignore"):
            B = -np.where(Dx > 1e-12, WD / Dx, 0.0)
        B[np.diag_indices(k)] = 0.0
        B[np.diag_indices(k)] = -B.sum(axis=1)
        X = Vp @ (B @ X)
        X += centroid - X.mean(axis=0)
        Dx = dists(X)
        s_new = sigma(Dx)
        if s_old <= 1e-18 or (s_old - s_new) <= rel_tol * s_old:
            break
        s_old = s_new
    return X, it
