"""WCS: weighted component stitching (2018 paper section IV, eqs. 9-11).

Pipeline: patches as in ARAP; 2-4-stars (Algorithm 1) merged into LMCCs (Algorithm 2);
LMCC local coordinates by MDS + SMACOF on all their measured pairs; every LMCC offers all
its measured pairs with weight f(r) (eq. 11, logarithmic by default); patches keep weight 1;
the whole set is stitched by the same alternating least squares as ARAP (eq. 9).

The scale alpha of eq. 11 is not given in the paper. Redundant ratios of 2-4-stars are
small (a 5-vertex 2-4-star is a K5 with r = 0.1), so alpha = 1 would give weights of about
1.1, i.e. ARAP. alpha = 10 (weight 1.69 for r = 0.1) is our choice: a sweep of alpha in
{1, 10, 50, 200} on 12 tuning topologies (seed 99, disjoint from the benchmark seed 2018;
R in {40, 50, 60}, sigma in {1, 5}) showed no consistent winner (differences of 1-3 m on
mean errors of 30-58 m, sign changing with the setting).

Start of the alternation (ours; the paper does not say): MDS-MAP (classical MDS of the
shortest-path distances) instead of ARAP's AAAP. AAAP pins one component and chains affine
frames outward, so on a long sparse graph it folds the far ends back; the geodesic
distances of MDS-MAP keep the formation spread out, as the SDP's trace term does. Only
nodes the ranges do not pin down are affected much. Measured on the 60 tuning topologies
(seed 99; R in {40, 50} x sigma in {1, 2, 5}; mean error over all component nodes, m):
AAAP start 38.8/45.5/38.2/49.6/44.7/51.9, MDS-MAP start 33.5/33.9/34.2/35.1/34.9/38.8 (SDP
41.1/39.9/41.9/41.3/41.6/44.6); over the certified rigid sets 1.09/2.21/4.56/1.80/2.80/5.51
against 1.15/2.23/4.65/1.66/2.71/5.63 (a wash). The start, not the weighting, makes that
all-node difference: ARAP from the same MDS-MAP start gives 33.6/34.5/34.0/35.1/35.0/40.3
(the benchmark's ``arap_mds`` ablation). ARAP itself keeps AAAP, its reference code's start.

Final refinement: ``refine_iters`` (100 by default here, the WCKF's observation) adds a SMACOF on
every measured range, which the paper's WCS does not have; the benchmarks run WCS without it
(``wcs``) and with it (``wcs+smacof``). The figures below were measured with it, and with ARAP's
then-default final SMACOF (today's ``arap+smacof``).

Contained components (ours; ``drop_contained``, ``patches``). Eq. 6 is strict, so a
2-4-star or LMCC whose vertex set lies inside another LMCC never merges into it (the union
is the larger one, with the same ratio) and stays as a separate component; on the runtime
benchmark's graphs (n = 400, R = 60 m) 387 of 506 LMCCs were such subsets. An LMCC offers
every measured pair inside it, so a contained component offers only pairs the containing
LMCC already offers, realised from fewer constraints: it duplicates information. We drop
contained LMCCs (``drop_contained``), contained 2-4-stars before Algorithm 2 (they would
mostly end up contained in an LMCC; dropping them first cuts the merge candidates, n = 400:
merging 0.27 -> 0.01 s, with slightly different LMCCs) and, by the same rule, patches
whose vertex set lies
inside an LMCC (``patches="maximal"``; the text of IV-F uses patches for "the sparse parts
... not included in these LMCCs"). "uncovered" drops the patch of every node in an LMCC,
which also drops the patches joining an LMCC to its sparse surroundings. Measured on 60
tuning topologies (seed 99, R in {40, 50}, sigma in {1, 2, 5}; mean error over every
certified rigid set, m): all-patches WCS 1.09/2.21/4.57/1.78/2.80/5.52, drop_contained
1.09/2.21/4.57/1.84/2.77/5.51, + maximal patches 1.09/2.21/4.56/1.86/2.76/5.50, + contained
stars dropped before merging (the default) 1.09/2.21/4.56/1.80/2.80/5.51; "uncovered"
1.30/2.27/4.58/2.05/2.97/5.65 (worse). So the default keeps the accuracy and cuts the
component count (n = 400: 899 -> about 410, ARAP has 395), which is what brings WCS's cost
close to ARAP's (it still has twice the stitched terms: an LMCC offers all its pairs).

Iterations (h of Theorem 5; ours: 10, ARAP keeps its reference 40). The paper says WCS
"converges quickly than ARAP, i.e., using less number of iterations". Here neither
alternation meets its step tolerance within 40 iterations on sparse graphs, and for WCS
the later iterations fold the barely-constrained parts of its well-spread MDS-MAP start
while the certified rigid parts no longer change. Measured on the tuning seed 99 (15
topologies per setting, R in {40, 50} x sigma in {1, 2, 5}; mean error over all component
nodes, m) for h = 5 / 10 / 20 / 40: R40 39.3/39.1/39.2/39.2, 39.4/39.3/39.6/40.1,
40.6/40.1/39.7/39.8; R50 33.4/33.8/34.3/34.9, 33.2/32.9/33.6/34.5, 36.6/37.4/38.5/40.5; over
the certified rigid sets within +-0.08 m of each other in every setting. ARAP from its
AAAP start does not gain from stopping early (same sweep: R40 45.9/46.1/45.8/45.1,
51.6/50.7/50.0/49.1, 50.3/51.1/51.9/52.9; R50 48.7/49.5/50.3/50.2, 47.9/47.1/46.5/46.9,
51.1/50.6/50.5/49.7), so it keeps the reference code's 40. The WCKF warm-starts WCS from its
prediction and keeps 40 (``WckfConfig.wcs``; its figures were measured so). On the
benchmark seed 2018 (``uavrel formation bench static --runs 50 --radii 40,50``) h = 10 gives
WCS all-node errors 39.96/39.89/40.30 (R40) and 37.08/38.04/40.03 m (R50), below ARAP, SDP
and EKF in all six settings; at R50 s1 (first 19 topologies) against h = 40: all nodes 35.2
against 35.7 m, but every rigid set 1.84 against 1.73 m (ARAP 1.61): the early stop costs a
little on the localisable part there. Runtime (``bench runtime --runs 5``, fastest of 3
interleaved runs): WCS 0.07/0.12/0.33/0.58 s against ARAP 0.07/0.14/0.39/0.62 s at
n = 50/100/200/400.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from uavrel.formation.arap import refine, uncovered_edges
from uavrel.formation.patches import (Component, local_coordinates_many, patch_node_sets,
                                      patches_from)
from uavrel.formation.rangegraph import RangeGraph
from uavrel.formation.ratio import component_ratio, merge_components
from uavrel.formation.stars import detect_stars
from uavrel.formation.stitch import StitchConfig, StitchResult, stitch
from uavrel.formation.stress import smacof_batch


def weight(r: float, kind: str = "log", alpha: float = 10.0) -> float:
    """Eq. 11 weight functions; each is 1 at r = 0 and grows with r."""
    x = alpha * r
    if kind == "linear":
        return 1.0 + x
    if kind == "log":
        return 1.0 + math.log1p(max(x, -0.999999))
    if kind == "cubic":
        return (1.0 + x) ** 3
    if kind == "exp":
        return 1.0 - math.e + math.exp(1.0 + x)
    raise ValueError(f"unknown weight function {kind!r} (linear, log, cubic, exp)")


@dataclass(frozen=True)
class WcsConfig:
    weight_fn: str = "log"
    alpha: float = 10.0
    min_patch_degree: int = 3
    smacof_iters: int = 50
    smacof_tol: float = 1e-7
    use_patches: bool = True
    stitch: StitchConfig = field(default_factory=lambda: StitchConfig(init="mdsmap", max_iter=10))
    refine_iters: int = 100       # final SMACOF on all measured ranges (0 = off), as ARAP and SDP
    refine_tol: float = 1e-7
    lmcc_from_patch: bool = False  # LMCC start = rows of a patch that contains it (see below)
    lmcc_polish_iters: int = 10    # SMACOF iterations on the LMCC's pairs from that start
    drop_contained: bool = True    # drop stars / LMCCs whose vertex set lies inside another one
    patches: str = "maximal"       # "maximal" | "all" (eq. 9 literally) | "uncovered" (see doc)


@dataclass(frozen=True)
class WcsResult:
    stitch: StitchResult
    components: list[Component]
    n_stars: int
    n_lmcc: int

    @property
    def positions(self) -> np.ndarray:
        return self.stitch.positions


#: recent :func:`lmcc_sets` answers by (n, edges, drop_contained); see its doc
_LMCC_MEMO: OrderedDict[tuple[int, bytes, bool], tuple[list[frozenset[int]], int]] = OrderedDict()
_LMCC_MEMO_SIZE = 8


def lmcc_sets(g: RangeGraph, drop_contained: bool = False) -> tuple[list[frozenset[int]], int]:
    """LMCC vertex sets (Algorithm 2 over the 2-4-stars of Algorithm 1), and the star count.
    With ``drop_contained``, stars inside another star are dropped before merging and LMCCs
    inside another LMCC after it (module doc).

    They depend on the graph's topology alone (no distances), so the last few answers are
    kept by (n, edge list): the trackers that run WCS on one period's graph (``wckf`` and
    ``wckf+refined`` in the benchmarks) find the 2-4-stars once."""
    key = (g.n, np.ascontiguousarray(g.edges, dtype=np.int64).tobytes(), bool(drop_contained))
    hit = _LMCC_MEMO.get(key)
    if hit is None:
        hit = _lmcc_sets(g, drop_contained)
        _LMCC_MEMO[key] = hit
        while len(_LMCC_MEMO) > _LMCC_MEMO_SIZE:
            _LMCC_MEMO.popitem(last=False)
    else:
        _LMCC_MEMO.move_to_end(key)
    return list(hit[0]), hit[1]


def _lmcc_sets(g: RangeGraph, drop_contained: bool) -> tuple[list[frozenset[int]], int]:
    stars = detect_stars(g)
    sets = [s.nodes for s in stars]
    if drop_contained:
        sets = drop_contained_sets(sets)
    merged = merge_components(g, sets)
    if drop_contained:
        merged = drop_contained_sets(merged)
    return merged, len(stars)


def _inside_any(nodes: np.ndarray, sets: list[frozenset[int]]) -> bool:
    s = frozenset(int(v) for v in nodes)
    return any(s <= c for c in sets if len(c) >= len(s))


def drop_contained_sets(sets: list[frozenset[int]]) -> list[frozenset[int]]:
    """Keep only the sets that are no proper subset of another (input largest first)."""
    keep: list[frozenset[int]] = []
    for s in sorted(sets, key=lambda x: -len(x)):
        if not any(s <= k for k in keep):
            keep.append(s)
    return sorted(keep, key=lambda x: (-len(x), sorted(x)))


def wcs_components(g: RangeGraph, cfg: WcsConfig = WcsConfig()) -> tuple[list[Component], int, int]:
    """LMCCs (weight f(r), every measured pair inside) then patches (weight 1, centre-spoke
    pairs), then 2-node guards for uncovered edges. All local coordinates come from one
    batched MDS + SMACOF pass. Returns (components, number of 2-4-stars, number of LMCCs)."""
    merged, n_stars = lmcc_sets(g, cfg.drop_contained)
    lsets = [np.array(sorted(s), dtype=int) for s in merged]
    psets = patch_node_sets(g, cfg.min_patch_degree) if cfg.use_patches else []
    if cfg.patches == "uncovered":
        covered = set().union(*merged) if merged else set()
        psets = [p for p in psets if int(p[0]) not in covered]
    elif cfg.patches == "maximal":
        holding: dict[int, list[frozenset[int]]] = {}
        for c in merged:
            for v in c:
                holding.setdefault(v, []).append(c)
        psets = [p for p in psets if not _inside_any(p, holding.get(int(p[0]), []))]
    elif cfg.patches != "all":
        raise ValueError(f"unknown patches mode {cfg.patches!r} (all, uncovered)")
    if cfg.lmcc_from_patch and psets:
        local = _lmcc_from_patches(g, lsets, psets, cfg)
    else:
        local = local_coordinates_many(g, lsets + psets, cfg.smacof_iters, cfg.smacof_tol)
    lmccs = []
    for nodes, idx, (coords, pairs) in zip(merged, lsets, local[:len(lsets)]):
        r = component_ratio(g.adjacency, nodes)
        lmccs.append(Component(idx, coords, pairs, weight(r, cfg.weight_fn, cfg.alpha), "lmcc", r))
    comps = lmccs + patches_from(psets, [x for x, _ in local[len(lsets):]])
    return comps + uncovered_edges(g, comps), n_stars, len(lmccs)


def _lmcc_from_patches(g: RangeGraph, lsets: list[np.ndarray], psets: list[np.ndarray],
                       cfg: WcsConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """Local coordinates of LMCCs from the patch fits (``lmcc_from_patch``), then patches.

    A 2-4-star with centres (i, j) lies inside patch i ({i} + N(i)), and so does any LMCC
    that one node is adjacent to entirely. Such an LMCC starts from the rows of that patch's
    SMACOF fit (a fit of a superset of its pairs) and gets ``lmcc_polish_iters`` SMACOF
    iterations on its own pairs, instead of MDS completion + a full SMACOF. An LMCC inside
    no patch is fitted from MDS as before. Returns [(coords, local edges)] for lsets + psets.
    Off by default: on the runtime benchmark's graphs (R = 60, sigma = 1, 3 topologies) it
    cut WCS time by a third (n = 50: 0.34 against 0.51 s; n = 100: 1.63 against 2.52 s, on
    a loaded host) but raised the mean error (17.7 against 16.5 m; 110.0 against 101.5 m),
    and WCS stayed slower than ARAP (0.29 s; 0.56 s) anyway.
    """
    plocal = local_coordinates_many(g, psets, cfg.smacof_iters, cfg.smacof_tol)
    by_centre = {int(ps[0]): (ps, X) for ps, (X, _) in zip(psets, plocal)}
    starts, subs, unfit = [], [], []
    for r, nodes in enumerate(lsets):
        sub = g.induced(nodes)
        subs.append(sub)
        found = None
        for v in nodes:
            hit = by_centre.get(int(v))
            if hit is not None and len(hit[0]) >= len(nodes):
                pos = {int(u): k for k, u in enumerate(hit[0])}
                if all(int(u) in pos for u in nodes):
                    found = hit[1][[pos[int(u)] for u in nodes]]
                    break
        if found is None:
            unfit.append(r)
            starts.append(None)
        else:
            starts.append(found)
    fitted = local_coordinates_many(g, [lsets[r] for r in unfit], cfg.smacof_iters, cfg.smacof_tol)
    for r, (X, _) in zip(unfit, fitted):
        starts[r] = X
    polish = [r for r in range(len(lsets)) if r not in set(unfit)]
    if polish and cfg.lmcc_polish_iters > 0:
        Xp = smacof_batch([starts[r] for r in polish], [subs[r].edges for r in polish],
                          [subs[r].d_m for r in polish], cfg.lmcc_polish_iters, cfg.smacof_tol)
        for r, X in zip(polish, Xp):
            starts[r] = X
    return [(starts[r], subs[r].edges) for r in range(len(lsets))] + plocal


def wcs(g: RangeGraph, cfg: WcsConfig = WcsConfig(), init: np.ndarray | None = None) -> WcsResult:
    """Positions (g.n, 3) of a connected range graph, up to a rigid motion and reflection."""
    comps, n_stars, n_lmcc = wcs_components(g, cfg)
    res = refine(stitch(g.n, comps, cfg.stitch, g, init), g, cfg.refine_iters, cfg.refine_tol)
    return WcsResult(res, comps, n_stars, n_lmcc)
