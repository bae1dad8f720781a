# Section VI-A of the 2023 paper with 10 UAVs: UWB range 100 m with Gaussian noise, a
# front-mounted 960x540 camera at 10 Hz, a common-view edge only above 15 matched pairs.
# The box is sized so each UAV has about 4 UWB neighbours (Table I sparsity); check with
#   python tools/calibrate_edges.py scenarios/paper-10.yaml
name: paper-10
description: 10 UAVs, paper section VI-A sensors, Table I sparsity.
seed: 1
n_uavs: 10
formation:
  kind: random_box
  box_m: [205, 205]
  altitude_m: [50, 70]
  min_separation_m: 20
  heading_spread_deg: 180
  tilt_spread_deg: 2
sensors:
  uwb: {range_m: 100, sigma_m: 0.1}
  camera: {width: 960, height: 540, fx: 300, fy: 300, pitch_down_deg: 10, rate_hz: 10}
  detection: {range_m: 100, sigma_px: 2.0, miss_rate: 0.05}
  common_view:
    front_end: synthetic
    n_features: 500
    min_matches: 15
    synthetic: {max_depth_m: 200}
network: {comm_range_m: 100, loss: 0.0, latency_ms: 1.0, bitrate_bps: 2.0e6}
estimation: {scheme: ripple, model: pbm, max_rounds: 60, stop_rel_tol: 1.0e-3}
