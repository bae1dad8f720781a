# 500 UAVs: the paper-100 formation and sensors (section VI-A) five times larger, with the
# synthetic-landmark front end, so that a swarm of 500 real processes (one Zenoh session each)
# fits one machine: `uavrel swarm up scenarios/synthetic-500.yaml` (agents forked from the
# launcher, docs/RUNTIME.md "Spawn modes"). The synthetic front end renders no images; its
# landmark field is built once by the launcher and shared by every forked agent.
# - Staggered rows 25 m apart with 5 m jitter at 110-130 m holding one heading (+-10 deg), UWB
#   ranging to the 3 nearest partners within 100 m, detections up to 50 m (as paper-100).
# - 300 features per image (paper-100: 1000 ORB features): every UAV hears every other's Init_cmd
#   over the radio plane, so its features are 500 x 500 deliveries; fewer keep that traffic and
#   the matching within a few minutes on 2 cores.
name: synthetic-500
description: 500 UAVs in formation flight, paper section VI-A sensors, synthetic landmarks.
seed: 1
n_uavs: 500
formation:
  kind: staggered
  spacing_m: 25
  jitter_m: 5
  altitude_m: [110, 130]
  heading_spread_deg: 10
  tilt_spread_deg: 2
sensors:
  uwb: {range_m: 100, sigma_m: 0.1, partners: 3}
  camera: {width: 960, height: 540, fx: 480, fy: 480, pitch_down_deg: 20, rate_hz: 10}
  detection: {range_m: 50, sigma_px: 2.0, miss_rate: 0.05}
  common_view:
    front_end: synthetic
    n_features: 300
    min_matches: 15
network: {comm_range_m: 100, loss: 0.0, latency_ms: 1.0, bitrate_bps: 2.0e6}
estimation: {scheme: ripple, model: pbm, max_rounds: 60, stop_rel_tol: 1.0e-3}
