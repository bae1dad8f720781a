# 100 UAVs in a jittered 10 x 10 lattice (75 m spacing, headings within +-60 deg): the paper's
# section VI-A sensors and Table I sparsity like paper-100, but a formation the measurements
# almost fully determine (93-98 of 100 UAVs on seeds 1-4, against 7-32 for the random box).
# It shows the block-coordinate schemes' slow mode at scale: LTI's drift over 14 layers is far
# above the centralized optimum and the paper's schemes barely remove it (docs/ARCHITECTURE.md,
# "Known limits").  Check the sparsity with
#   python tools/calibrate_edges.py scenarios/lattice-100.yaml
name: lattice-100
description: 100 UAVs in a jittered lattice, paper section VI-A sensors, Table I sparsity, well determined.
seed: 1
n_uavs: 100
formation:
  kind: grid
  spacing_m: 75
  jitter_m: 10
  altitude_m: [50, 70]
  heading_spread_deg: 60
  tilt_spread_deg: 2
sensors:
  uwb: {range_m: 100, sigma_m: 0.1}
  camera: {width: 960, height: 540, fx: 300, fy: 300, pitch_down_deg: 10, rate_hz: 10}
  detection: {range_m: 100, sigma_px: 2.0, miss_rate: 0.05}
  common_view:
    front_end: synthetic
    n_features: 500
    min_matches: 15
    synthetic: {max_depth_m: 135}
network: {comm_range_m: 100, loss: 0.0, latency_ms: 1.0, bitrate_bps: 2.0e6}
estimation: {scheme: ripple, model: pbm, max_rounds: 60, stop_rel_tol: 1.0e-3}
