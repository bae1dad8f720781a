# A small swarm that converges in seconds: the first thing to run. 10 UAVs, each rendering
# its own view of the procedural scene and running ORB on it. Common heading (+-30 deg),
# 110-130 m altitude, wide camera (fx 220) pitched 30 deg down, so neighbours' images
# overlap (see paper-10.yaml). Images: uavrel sim scenarios/quickstart.yaml --save-images
name: quickstart
description: 10 UAVs in a 230 m box, sparse like the paper's Table I, rendered images + ORB.
# Seed 2: a formation whose common views connect every UAV (python tools/calibrate_edges.py
# scenarios/quickstart.yaml --seeds 1 2 3 --observability: 4, 10, 10 of 10 determined).
seed: 2
n_uavs: 10
formation:
  kind: random_box
  box_m: [230, 230]
  altitude_m: [110, 130]
  heading_spread_deg: 30
sensors:
  uwb: {range_m: 100, sigma_m: 0.1}
  camera: {width: 960, height: 540, fx: 220, fy: 220, pitch_down_deg: 30, rate_hz: 10}
  detection: {range_m: 100, sigma_px: 2.0, miss_rate: 0.05}
  common_view:
    front_end: rendered
    n_features: 1000
    min_matches: 15
network: {comm_range_m: 100, loss: 0.0, latency_ms: 1.0, bitrate_bps: 2.0e6}
estimation: {scheme: ripple, model: pbm, max_rounds: 40}
