"""Classical MDS, distance-matrix completion for a local component, and MDS-MAP.

Classical MDS (BASELINES.md 4.5) needs every pairwise distance; a patch or a 2-4-star
has unmeasured pairs, completed here by the bounds rule of the ARAP reference code
(BASELINES.md 3.1): an unmeasured pair is probably farther apart than the longest range
either end measured (lower bound) and no farther than any two-hop path through a common
neighbour (upper bound); take the midpoint, clipped to the upper bound.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path


def classical_mds(D: np.ndarray, dim: int = 3) -> np.ndarray:
    """Coordinates (k, dim) whose distances best match the full matrix ``D`` (metres)."""
    k = len(D)
    D2 = D * D
    # double centring J D2 J without forming J: subtract row and column means, add the grand mean
    rm = D2.mean(axis=1)
    B = -0.5 * (D2 - rm[:, None] - rm[None, :] + rm.mean())
    B = (B + B.T) / 2
    if k > 64:                          # only the top ``dim`` eigenpairs are needed
        vals, vecs = sla.eigh(B, subset_by_index=[k - min(dim, k), k - 1])
    else:
        vals, vecs = np.linalg.eigh(B)
    order = np.argsort(vals)[::-1][:dim]
    lam = np.clip(vals[order], 0.0, None)
    X = vecs[:, order] * np.sqrt(lam)
    if X.shape[1] < dim:
        X = np.hstack([X, np.zeros((k, dim - X.shape[1]))])
    return X


def complete_local(D: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Fill the unknown entries of a local distance matrix by the ARAP bounds rule.

    ``D`` (k, k) holds measured distances where ``known`` is True (symmetric, diagonal
    ignored). Unmeasured pairs with no common neighbour get the lower bound.
    """
    k = len(D)
    known = known.copy()
    np.fill_diagonal(known, False)
    Dk = np.where(known, D, 0.0)
    rowmax = Dk.max(axis=1)
    lower = np.maximum(rowmax[:, None], rowmax[None, :])
    big = np.where(known, D, np.inf)
    # upper[j, l] = min_q big[j, q] + big[q, l]  (two-hop paths through a measured common neighbour)
    upper = np.full((k, k), np.inf)
    for q in range(k):
        np.minimum(upper, big[:, q, None] + big[None, q, :], out=upper)
    est = np.where(np.isfinite(upper), np.minimum(0.5 * (lower + upper), upper), lower)
    out = np.where(known, D, est)
    np.fill_diagonal(out, 0.0)
    return out


def mds_map(n: int, edges: np.ndarray, d: np.ndarray, dim: int = 3) -> np.ndarray:
    """MDS-MAP (Shang et al. 2003): shortest-path distances, then classical MDS.

    Unreachable pairs (a disconnected graph) get the largest finite path length.
    """
    if n == 0:
        return np.zeros((0, dim))
    W = csr_matrix((np.concatenate([d, d]),
                    (np.concatenate([edges[:, 0], edges[:, 1]]),
                     np.concatenate([edges[:, 1], edges[:, 0]]))), shape=(n, n))
    S = shortest_path(W, directed=False)
    finite = np.isfinite(S)
    if not finite.all():
        S[~finite] = S[finite].max() if finite.any() else 0.0
    return classical_mds(S, dim)
