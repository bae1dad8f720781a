# The quickstart swarm with the synthetic-landmark front end and random headings: no
# images to render, so it is the fast scenario for tests and first experiments.
name: synthetic-quickstart
description: 10 UAVs in a 220 m box, sparse like the paper's Table I, synthetic landmarks.
seed: 1
n_uavs: 10
formation:
  kind: random_box
  box_m: [230, 230]
  altitude_m: [50, 70]
  heading_spread_deg: 180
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
estimation: {scheme: ripple, model: pbm, max_rounds: 40}
