"""ARAP component stitching (Zhang et al. 2010; 2018 paper section III-A/B, eq. 4).

Patches (Definition 2) with MDS + SMACOF local coordinates, stitched by the local-global
alternation of ``stitch.py`` with unit weights, from an AAAP start: eq. 4 as the paper uses it
(section III-B), which ends with the alternation. ``refine_iters > 0`` adds a final SMACOF on
every measured range (ours; the benchmarks' labelled ``arap+smacof``): it is not in the paper's
ARAP and takes part of WCS's margin away (``uavrel paper jsac18-table3`` shows both).

Guard (ours, not in the reference code): a measured edge that no patch offers as a
centre-spoke pair (both ends have fewer than 3 neighbours) is added as a 2-node
component, so the global Laplacian stays connected on a connected graph. Its Procrustes
rotation only aligns the pair's direction, i.e. it acts as a distance constraint.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from uavrel.formation.patches import Component, build_patches
from uavrel.formation.rangegraph import RangeGraph
from uavrel.formation.stitch import StitchConfig, StitchResult, stitch
from uavrel.formation.stress import smacof


@dataclass(frozen=True)
class ArapConfig:
    min_patch_degree: int = 3
    smacof_iters: int = 50
    smacof_tol: float = 1e-7
    stitch: StitchConfig = field(default_factory=StitchConfig)
    refine_iters: int = 0         # final SMACOF on all measured ranges (0 = off, the paper's eq. 4)
    refine_tol: float = 1e-7


#: the final SMACOF of the labelled ``arap+smacof`` and ``wcs+smacof`` variants
REFINE_ITERS = 100


def refine(res: StitchResult, g: RangeGraph, iters: int, tol: float) -> StitchResult:
    """Final stress (eq. 1) refinement of a stitched solution on every measured range.

    Stitching minimises its own energy (eq. 4 / eq. 9), not the stress of the ranges; a
    few SMACOF steps from the stitched solution are the standard last step of
    stitching-based localisation, and the SDP baseline gets the same (BASELINES.md 4.2)."""
    if iters <= 0 or g.m == 0:
        return res
    X, _ = smacof(res.positions, g.edges, g.d_m, max_iter=iters, rel_tol=tol)
    return replace(res, positions=X)


def uncovered_edges(g: RangeGraph, components: list[Component]) -> list[Component]:
    """2-node components for measured edges no component offers as a pair."""
    if g.m == 0:
        return []
    keys = [np.zeros(0, dtype=np.int64)]
    for c in components:
        a, b = c.nodes[c.pairs[:, 0]], c.nodes[c.pairs[:, 1]]
        keys.append(np.minimum(a, b).astype(np.int64) * g.n + np.maximum(a, b))
    edge_keys = g.edges[:, 0].astype(np.int64) * g.n + g.edges[:, 1]
    missing = np.flatnonzero(~np.isin(edge_keys, np.concatenate(keys)))
    return [Component(g.edges[e].copy(), np.array([[0.0, 0, 0], [g.d_m[e], 0, 0]]),
                      np.array([[0, 1]]), 1.0, "edge") for e in missing]


def arap_components(g: RangeGraph, cfg: ArapConfig = ArapConfig()) -> list[Component]:
    patches = build_patches(g, cfg.min_patch_degree, cfg.smacof_iters, cfg.smacof_tol)
    return patches + uncovered_edges(g, patches)


def arap(g: RangeGraph, cfg: ArapConfig = ArapConfig(),
         init: np.ndarray | None = None) -> StitchResult:
    """Positions (g.n, 3) of a connected range graph, up to a rigid motion and reflection."""
    res = stitch(g.n, arap_components(g, cfg), cfg.stitch, g, init)
    return refine(res, g, cfg.refine_iters, cfg.refine_tol)
