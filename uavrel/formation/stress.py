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
    """
    X = np.array(X0, dtype=float)
    k = len(X)
    if len(edges) == 0 or k < 2:
        return X, 0
    w = np.ones(len(edges)) if w is None else np.asarray(w, dtype=float)
    a, b = edges[:, 0], edges[:, 1]
    V = np.zeros((k, k))
    np.add.at(V, (a, b), -w)
    np.add.at(V, (b, a), -w)
    V[np.diag_indices(k)] = -V.sum(axis=1)
    Vp = np.linalg.pinv(V + np.ones((k, k)) / k) - np.ones((k, k)) / k
    s_old = stress(X, edges, d, w)
    it = 0
    for it in range(1, max_iter + 1):
        diff = X[a] - X[b]
        dist = np.linalg.norm(diff, axis=1)
        ratio = np.where(dist > 1e-12, w * d / np.maximum(dist, 1e-12), 0.0)
        # B(X) X computed edge-wise: row i gets sum_j ratio_ij (x_i - x_j)
        BX = np.zeros_like(X)
        contrib = ratio[:, None] * diff
        np.add.at(BX, a, contrib)
        np.add.at(BX, b, -contrib)
        Xn = Vp @ BX
        # keep the centroid of X0 (Guttman transform returns a centred solution)
        Xn += X.mean(axis=0) - Xn.mean(axis=0)
        s_new = stress(Xn, edges, d, w)
        X = Xn
        if s_old <= 1e-18 or (s_old - s_new) <= rel_tol * s_old:
            break
        s_old = s_new
    return X, it
