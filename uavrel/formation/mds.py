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
    return classical_mds_many(D[None], dim)[0]


def classical_mds_many(D: np.ndarray, dim: int = 3) -> np.ndarray:
    """:func:`classical_mds` of a stack (S, k, k) of same-size matrices: (S, k, dim).

    One stacked eigendecomposition (the same LAPACK routine per matrix as one call each),
    so many small components (patches, LMCCs) cost one call instead of one each."""
    S, k = D.shape[0], D.shape[1]
    D2 = D * D
    # double centring J D2 J without forming J: subtract row and column means, add the grand mean
    rm = D2.mean(axis=2)
    B = -0.5 * (D2 - rm[:, :, None] - rm[:, None, :] + rm.mean(axis=1)[:, None, None])
    B = (B + np.transpose(B, (0, 2, 1))) / 2
    out = np.zeros((S, k, dim))
    if k > 64:                          # only the top ``dim`` eigenpairs are needed
        eig = [sla.eigh(Bs, subset_by_index=[k - min(dim, k), k - 1]) for Bs in B]
    else:
        vals, vecs = np.linalg.eigh(B)
        eig = list(zip(vals, vecs))
    for s, (v, V) in enumerate(eig):
        order = np.argsort(v)[::-1][:dim]
        lam = np.clip(v[order], 0.0, None)
        X = V[:, order] * np.sqrt(lam)
        out[s, :, :X.shape[1]] = X
    return out


def complete_local(D: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Fill the unknown entries of a local distance matrix by the ARAP bounds rule.

    ``D`` (k, k) holds measured distances where ``known`` is True (symmetric, diagonal
    ignored). Unmeasured pairs with no common neighbour get the lower bound.
    """
    return complete_local_many(D[None], known[None])[0]


#: elements of the (S, k, chunk, k) two-hop sums formed at once by :func:`complete_local_many`
_TWO_HOP_CHUNK = 1 << 20


def complete_local_many(D: np.ndarray, known: np.ndarray) -> np.ndarray:
    """:func:`complete_local` of a stack (S, k, k): every matrix at once, the two-hop upper
    bound min_q d_jq + d_ql as a broadcast minimum over chunks of q (the minimum is exact,
    so the chunking does not change a value)."""
    S, k = D.shape[0], D.shape[1]
    known = known.copy()
    d = np.arange(k)
    known[:, d, d] = False
    Dk = np.where(known, D, 0.0)
    rowmax = Dk.max(axis=2) if k else np.zeros((S, 0))
    lower = np.maximum(rowmax[:, :, None], rowmax[:, None, :])
    big = np.where(known, D, np.inf)
    # upper[j, l] = min_q big[j, q] + big[q, l]  (two-hop paths through a measured common neighbour)
    upper = np.full((S, k, k), np.inf)
    step = max(1, _TWO_HOP_CHUNK // max(S * k * k, 1))
    for q0 in range(0, k, step):
        q = slice(q0, q0 + step)
        np.minimum(upper, (big[:, :, q, None] + big[:, None, q, :]).min(axis=2), out=upper)
    est = np.where(np.isfinite(upper), np.minimum(0.5 * (lower + upper), upper), lower)
    out = np.where(known, D, est)
    out[:, d, d] = 0.0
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
