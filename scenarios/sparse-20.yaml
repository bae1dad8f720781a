# Section VI-A of the 2023 paper with 20 UAVs: UWB range 100 m with Gaussian noise, a
# front-mounted 960x540 camera at 10 Hz, and the rendered front end: every UAV renders its
# own view of the procedural scene and runs ORB on it (N_c = 1000); a common-view edge exists
# only where two real images match and verify with more than 15 inliers.
# ORB does not match across large viewpoint changes, so the swarm flies a common heading
# (+-30 deg) at 110-130 m, and the camera is wide (fx 220, 131 deg horizontal) and pitched
# 30 deg down: neighbours see the same ground and the UAVs ahead of them. The box gives about
# 4 UWB neighbours per UAV (Table I sparsity); check with
#   python tools/calibrate_edges.py scenarios/paper-20.yaml
# The synthetic-landmark front end runs the same geometry with
#   --set sensors.common_view.front_end=synthetic
name: sparse-20
description: the hard case. 20 UAVs spread so that about 4 UAVs are within the 100 m UWB range (unit-disk ranging); most of the swarm is not determined.
seed: 1
n_uavs: 20
formation:
  kind: random_box
  box_m: [320, 320]
  altitude_m: [110, 130]
  min_separation_m: 20
  heading_spread_deg: 30
  tilt_spread_deg: 2
sensors:
  uwb: {range_m: 100, sigma_m: 0.1}
  camera: {width: 960, height: 540, fx: 220, fy: 220, pitch_down_deg: 30, rate_hz: 10}
  detection: {range_m: 100, sigma_px: 2.0, miss_rate: 0.05}
  common_view:
    front_end: rendered
    n_features: 1000
    min_matches: 15
network: {comm_range_m: 100, loss: 0.0, latency_ms: 1.0, bitrate_bps: 2.0e6}
estimation: {scheme: ripple, model: pbm, max_rounds: 60, stop_rel_tol: 1.0e-3}
