"""Tracking regimes: the paper's expanding swarm and the fast one, from their files (issue 22)."""

from __future__ import annotations

import numpy as np
import pytest

from uavrel.formation.bench import filter_noise
from uavrel.formation.generate import (ExpandingConfig, MotionConfig, expanding_motion_controls,
                                       rng_for)
from uavrel.formation.rangegraph import measure_ranges
from uavrel.formation.regime import RegimeError, load_regime


def test_the_named_regime_files_are_the_configurations():
    assert load_regime("expanding") == ExpandingConfig()
    assert load_regime("fast") == MotionConfig()


def test_bad_regime_files_are_one_line_errors(tmp_path):
    p = tmp_path / "r.yaml"
    p.write_text("kind: expanding\nspeed: 3\n")
    with pytest.raises(RegimeError, match="unknown key"):
        load_regime(str(p))
    p.write_text("n: 30\n")
    with pytest.raises(RegimeError, match="kind"):
        load_regime(str(p))
    with pytest.raises(RegimeError, match="cannot read"):
        load_regime(str(tmp_path / "missing.yaml"))
    p.write_text("kind: expanding\ndt_s: 0\n")
    with pytest.raises(RegimeError, match="positive"):
        load_regime(str(p))


def test_the_swarm_starts_dense_and_thins_out_and_the_controls_replay_it():
    cfg = ExpandingConfig(slots=101)
    X, acc = expanding_motion_controls(cfg, rng_for(2018, "tracking-motion", 0))
    deg = [measure_ranges(X[t], 45.0, 0.0, rng_for(1, "r", t)).degree().mean() for t in (0, 50, 100)]
    assert deg[0] == cfg.n - 1                          # complete at the start
    assert deg[0] > deg[1] > deg[2]                     # sparser as it spreads
    assert (X >= 0).all() and (X <= cfg.cube_m).all()
    # the commanded accelerations reproduce the motion up to the collision pushes
    dt = cfg.dt_s
    v0 = (X[1] - X[0]) / dt - acc[0] * dt / 2
    v = v0
    err = []
    for t in range(cfg.slots - 1):
        pred = X[t] + v * dt + acc[t] * dt * dt / 2
        err.append(np.linalg.norm(pred - X[t + 1], axis=1).mean())
        v = (X[t + 1] - X[t]) / dt + acc[t] * dt / 2
    assert np.median(err) < 0.05


def test_filter_noise_follows_the_regime():
    sa, gain, sac = filter_noise(ExpandingConfig())
    assert gain == "midpoint" and sa == pytest.approx(np.sqrt(2 * 400 / 9) / 0.25)
    assert filter_noise(MotionConfig())[1] == "euler"


def test_the_fast_regime_stays_a_named_alternative_of_the_benchmark():
    from dataclasses import replace

    from uavrel.formation.bench import MethodConfigs, TrackingSettings, settings_to_json, tracking_trial

    fast = replace(load_regime("fast"), slots=3, n=6)
    s = TrackingSettings(runs=1, motion=fast, methods=("wckf", "arap"))
    rec = tracking_trial(s, 55, 1, 0, MethodConfigs())
    assert len(rec["per_slot"]["wckf"]) == 3 and len(rec["mean_degree"]) == 3
    assert settings_to_json(s)["regime"] == "fast"
    assert settings_to_json(TrackingSettings())["regime"] == "expanding"
