"""The published algorithms under their plain names, our additions labelled (issue 22)."""

from __future__ import annotations

import numpy as np
import pytest

from uavrel.formation.arap import REFINE_ITERS, ArapConfig, arap, arap_components
from uavrel.formation.bench import MethodConfigs, VARIANTS, run_static_methods, paper_wckf_config
from uavrel.formation.ekf import EKFTracker, KfConfig
from uavrel.formation.generate import rng_for, static_topology
from uavrel.formation.paper_values import TABLE3, TABLE4, improvement_from_errors
from uavrel.formation.rangegraph import measure_ranges
from uavrel.formation.sdp import sdp
from uavrel.formation.stitch import stitch
from uavrel.formation.stress import smacof


def _graph(n=18, R=60.0, sigma=1.0, k=0):
    X = static_topology(n, (150.0, 80.0, 80.0), rng_for(7, "t", k))
    g = measure_ranges(X, R, sigma, rng_for(7, "r", k))
    nodes = g.largest_component()
    return g.induced(nodes), X[nodes]


def _stress(P, g):
    return float(np.sum((np.linalg.norm(P[g.edges[:, 0]] - P[g.edges[:, 1]], axis=1) - g.d_m) ** 2))


def test_arap_default_ends_with_eq4_and_arap_smacof_refines_it():
    g, _ = _graph()
    assert ArapConfig().refine_iters == 0
    plain = arap(g).positions
    assert np.allclose(plain, stitch(g.n, arap_components(g), ArapConfig().stitch, g).positions)
    est, _, _ = run_static_methods(("arap", "arap+smacof"), g, MethodConfigs())
    assert np.allclose(est["arap"], plain)
    ref, _ = smacof(plain, g.edges, g.d_m, max_iter=REFINE_ITERS, rel_tol=1e-7)
    assert np.allclose(est["arap+smacof"], ref)
    assert _stress(est["arap+smacof"], g) < _stress(plain, g)


def test_sdp_default_is_the_relaxation_alone():
    g, _ = _graph(n=12)
    res = sdp(g)
    assert np.array_equal(res.positions, res.raw_positions)
    est, _, notes = run_static_methods(("sdp", "sdp+smacof"), g, MethodConfigs())
    assert notes["sdp_status"] in ("optimal", "optimal_inaccurate")
    assert _stress(est["sdp+smacof"], g) <= _stress(est["sdp"], g)


def test_every_method_name_is_explained_and_wcs_variant_refines_wcs():
    g, _ = _graph()
    est, secs, _ = run_static_methods(("wcs", "wcs+smacof", "ekf", "iekf"), g, MethodConfigs())
    assert set(est) == set(secs) == {"wcs", "wcs+smacof", "ekf", "iekf"}
    assert _stress(est["wcs+smacof"], g) <= _stress(est["wcs"], g)
    for m in ("wcs", "arap", "sdp", "ekf", "wckf", "wcs+smacof", "arap+smacof", "sdp+smacof",
              "ekf+smacof", "wckf+refined"):
        assert VARIANTS[m]
    cfg = paper_wckf_config(KfConfig())
    assert (cfg.observe, cfg.along_range, cfg.edge_dof, cfg.adaptive_noise, cfg.wcs.refine_iters) == \
        ("components", False, False, False, 0)


def test_ekf_initialisation_is_an_option():
    g, _ = _graph()
    ranges = [(int(i), int(j), float(d)) for (i, j), d in zip(g.edges, g.d_m)]
    a = EKFTracker(KfConfig(init="mdsmap")).step(ranges, 0.0)
    b = EKFTracker(KfConfig(init="mdsmap+smacof")).step(ranges, 0.0)
    assert a.keys() == b.keys()
    assert not np.allclose(np.array([a[k] for k in a]), np.array([b[k] for k in a]))
    with pytest.raises(ValueError, match="unknown EKF init"):
        EKFTracker(KfConfig(init="magic"))


def test_paper_improvements_recomputed_from_the_printed_errors():
    assert improvement_from_errors(TABLE3[(55, 5)]) == pytest.approx(37.6, abs=0.05)
    assert TABLE3[(55, 5)]["pct"] == 32.5              # what the paper prints
    for table in (TABLE3, TABLE4):
        for key, row in table.items():
            if (table, key) != (TABLE3, (55, 5)):
                assert improvement_from_errors(row) == pytest.approx(row["pct"], abs=0.1)
