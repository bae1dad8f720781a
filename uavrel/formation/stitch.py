"""Weighted component stitching: the local-global alternation shared by ARAP and WCS.

Energy (2018 paper eq. 9; eq. 4 is the unit-weight, patch-only case):

    F(P, {R_k}) = sum_k w_k sum_{(a,b) in pairs_k} || (p_a - p_b) - R_k (q_a - q_b) ||^2,

with R_k in O(3): local frames may be mirrored (BASELINES.md 3.3), so the Procrustes step
has no determinant fix. Local step: R_k = V U^T from the SVD of
S_k = sum w (q_a - q_b)(p_a - p_b)^T. Global step: dF/dP = 0 is the weighted Laplacian
system L P = B(R) (the exact gradient of eq. 9; the paper's eq. 10 writes the same
equations with the weights folded into a per-node normalisation). L does not change
between iterations, so it is factored once; the translation gauge is fixed by adding
11^T/n (zero-centroid solution).

Initialisation (BASELINES.md 3.2): AAAP, the same energy with each R_k replaced by a free
3x3 matrix A_k, the heaviest (then largest) component pinned to A = I. MDS-MAP is the
alternative.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from uavrel.formation.mds import mds_map
from uavrel.formation.patches import Component
from uavrel.formation.rangegraph import RangeGraph


@dataclass(frozen=True)
class StitchConfig:
    max_iter: int = 40            # ARAP reference default
    rel_tol: float = 1e-6         # stop when ||P_new - P_old||_F <= rel_tol * ||P||_F
    energy_tol: float = 0.0       # or when the ALS energy drops by <= energy_tol * F (0 = off)
    init: str = "aaap"            # "aaap" | "mdsmap"


@dataclass(frozen=True)
class StitchResult:
    positions: np.ndarray         # (n, 3)
    rotations: np.ndarray         # (K, 3, 3) component -> global frame
    iterations: int
    energy: float
    term_residual2: np.ndarray    # (T,) squared residual per stitched pair (unweighted)


@dataclass(frozen=True)
class _Terms:
    a: np.ndarray                 # (T,) global node a
    b: np.ndarray                 # (T,) global node b
    k: np.ndarray                 # (T,) component index
    dq: np.ndarray                # (T, 3) q_a - q_b in the component frame
    w: np.ndarray                 # (T,) weight
    sel: sp.csr_matrix | None = None   # (K, I) incidence -> component selector
    inc: sp.csr_matrix | None = None   # (n, I) incidence -> node selector
    inc_k: np.ndarray | None = None    # (I,) component of each (component, node) incidence
    inc_node: np.ndarray | None = None  # (I,) node of each incidence
    inc_c: np.ndarray | None = None    # (I, 3) sum of signed weighted dq at that incidence


def _terms(components: list[Component], n: int | None = None) -> _Terms:
    a, b, k, dq, w = [], [], [], [], []
    for idx, c in enumerate(components):
        la, lb = c.pairs[:, 0], c.pairs[:, 1]
        a.append(c.nodes[la]); b.append(c.nodes[lb])
        k.append(np.full(len(la), idx)); dq.append(c.coords[la] - c.coords[lb])
        w.append(np.full(len(la), c.weight))
    cat = lambda xs, shape: np.concatenate(xs) if xs else np.zeros(shape)
    t = _Terms(cat(a, (0,)).astype(int), cat(b, (0,)).astype(int), cat(k, (0,)).astype(int),
               cat(dq, (0, 3)), cat(w, (0,)))
    if n is None:
        return t
    # Node incidences: the ALS steps touch the terms only through, per (component k, node v),
    # c_kv = sum_{terms of k at v} +-w dq (+ where v = a, - where v = b), because
    # S_k = sum_t w dq_t (p_a - p_b)^T = sum_v c_kv p_v^T and the global right-hand side at v
    # is sum_k R_k c_kv. An LMCC offers all its pairs, so this has far fewer rows than terms.
    K = len(components)
    wdq = t.w[:, None] * t.dq
    key = np.concatenate([t.k * n + t.a, t.k * n + t.b])
    uniq, inv = np.unique(key, return_inverse=True)
    I = len(uniq)
    c = np.zeros((I, 3))
    np.add.at(c, inv.ravel(), np.concatenate([wdq, -wdq]))
    inc_k, inc_node = uniq // n, uniq % n
    cols = np.arange(I)
    sel = sp.csr_matrix((np.ones(I), (inc_k, cols)), shape=(K, I))
    inc = sp.csr_matrix((np.ones(I), (inc_node, cols)), shape=(n, I))
    return _Terms(t.a, t.b, t.k, t.dq, t.w, sel, inc, inc_k, inc_node, c)


def _laplacian(n: int, t: _Terms) -> np.ndarray:
    L = np.zeros((n, n))
    np.add.at(L, (t.a, t.b), -t.w)
    np.add.at(L, (t.b, t.a), -t.w)
    L[np.diag_indices(n)] = 0.0
    L[np.diag_indices(n)] = -L.sum(axis=1)
    return L


def _rotations(P: np.ndarray, t: _Terms, K: int) -> np.ndarray:
    if t.sel is not None:
        outer = t.inc_c[:, :, None] * P[t.inc_node][:, None, :]
        S = np.asarray(t.sel @ outer.reshape(-1, 9)).reshape(K, 3, 3)
    else:
        dp = P[t.a] - P[t.b]
        outer = (t.w[:, None] * t.dq)[:, :, None] * dp[:, None, :]
        S = np.zeros((K, 3, 3))
        np.add.at(S, t.k, outer)
    U, _, Vt = np.linalg.svd(S)
    return np.transpose(Vt, (0, 2, 1)) @ np.transpose(U, (0, 2, 1))


def _global_rhs(n: int, R: np.ndarray, t: _Terms) -> np.ndarray:
    if t.inc is not None:
        return np.asarray(t.inc @ np.einsum("tij,tj->ti", R[t.inc_k], t.inc_c))
    v = t.w[:, None] * np.einsum("tij,tj->ti", R[t.k], t.dq)
    B = np.zeros((n, 3))
    np.add.at(B, t.a, v)
    np.add.at(B, t.b, -v)
    return B


def _energy(P: np.ndarray, R: np.ndarray, t: _Terms) -> tuple[float, np.ndarray]:
    r = (P[t.a] - P[t.b]) - np.einsum("tij,tj->ti", R[t.k], t.dq)
    r2 = np.sum(r * r, axis=1)
    return float(np.sum(t.w * r2)), r2


def aaap(n: int, components: list[Component], t: _Terms) -> np.ndarray:
    """As-affine-as-possible linear start (BASELINES.md 3.2), anchor = heaviest, largest."""
    K = len(components)
    anchor = max(range(K), key=lambda i: (components[i].weight, len(components[i].nodes), -i))
    free = np.ones(K, dtype=bool); free[anchor] = False
    col = -np.ones(K, dtype=int); col[free] = n + 3 * np.arange(int(free.sum()))
    T = len(t.a)
    rows = np.arange(T)
    sw = np.sqrt(t.w)
    # residual per axis c: (p_a - p_b) - a_k . dq  (a_k = row c of A_k); anchor: a_k = e_c fixed
    r_idx = [rows, rows]; c_idx = [t.a, t.b]; vals = [sw, -sw]
    fk = free[t.k]
    for j in range(3):
        r_idx.append(rows[fk]); c_idx.append(col[t.k[fk]] + j); vals.append(-sw[fk] * t.dq[fk, j])
    N = n + 3 * int(free.sum())
    J = sp.csr_matrix((np.concatenate(vals), (np.concatenate(r_idx), np.concatenate(c_idx))),
                      shape=(T, N))
    y = np.zeros((T, 3))
    y[~fk] = sw[~fk, None] * t.dq[~fk]
    r, c = np.divmod(np.arange(n * n), n)
    gauge = sp.csc_matrix((np.full(n * n, 1.0 / n), (r, c)), shape=(N, N))   # 11^T / n on p
    M = (J.T @ J).tocsc() + gauge + sp.identity(N, format="csc") * 1e-9
    X = spla.splu(M).solve(np.asarray(J.T @ y))
    return X[:n]


@dataclass(frozen=True)
class StitchSystem:
    """What the alternation of one component set needs whatever its start: the stitched
    terms and the Cholesky factor of the global step's matrix. Built by :func:`prepare`;
    a caller stitching the same components from two starts (the WCKF's warm start and
    restart) builds it once."""
    n: int
    components: list[Component]
    terms: _Terms
    factor: tuple | None


def prepare(n: int, components: list[Component]) -> StitchSystem:
    """The :class:`StitchSystem` of ``components`` over ``n`` nodes."""
    t = _terms(components, n)
    if not components or n == 0:
        return StitchSystem(n, components, t, None)
    L = _laplacian(n, t) + np.ones((n, n)) / n + 1e-9 * np.eye(n)
    return StitchSystem(n, components, t, sla.cho_factor(L))


def stitch(n: int, components: list[Component], cfg: StitchConfig = StitchConfig(),
           graph: RangeGraph | None = None, init: np.ndarray | None = None,
           system: StitchSystem | None = None) -> StitchResult:
    """Solve eq. 9 by alternating least squares from AAAP, MDS-MAP or a given ``init``
    (``system``: :func:`prepare` of these ``n`` and ``components``, if already built)."""
    if system is None:
        system = prepare(n, components)
    elif system.n != n or system.components is not components:
        raise ValueError("stitch: the prepared system is of another component set")
    t = system.terms
    K = len(components)
    if K == 0 or n == 0:
        return StitchResult(np.zeros((n, 3)), np.zeros((0, 3, 3)), 0, 0.0, np.zeros(0))
    if init is not None:
        P = np.array(init, dtype=float)
    elif cfg.init == "mdsmap":
        if graph is None:
            raise ValueError("init='mdsmap' needs the range graph")
        P = mds_map(n, graph.edges, graph.d_m)
    else:
        P = aaap(n, components, t)
    factor = system.factor
    it = 0
    R = _rotations(P, t, K)
    F_old = _energy(P, R, t)[0] if cfg.energy_tol > 0 else 0.0
    for it in range(1, cfg.max_iter + 1):
        Pn = sla.cho_solve(factor, _global_rhs(n, R, t))
        step = np.linalg.norm(Pn - P)
        P = Pn
        R = _rotations(P, t, K)
        if step <= cfg.rel_tol * max(np.linalg.norm(P - P.mean(axis=0)), 1e-12):
            break
        if cfg.energy_tol > 0:                     # ALS never increases F: a plateau is convergence
            F_new = _energy(P, R, t)[0]
            if F_old - F_new <= cfg.energy_tol * max(F_old, 1e-12):
                break
            F_old = F_new
    F, r2 = _energy(P, R, t)
    return StitchResult(P, R, it, F, r2)
