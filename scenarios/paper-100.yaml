# Section VI-A of the 2023 paper with 100 UAVs, in a regime where the measurements determine every
# UAV. The paper gives: UWB range 100 m with Gaussian noise, a front-mounted 960x540 camera at
# 10 Hz, ORB features (N_c = 1000), a common-view edge only above 15 matches. The rest is ours,
# each choice physically plausible:
# - Formation flight: staggered rows (a triangular lattice, 25 m between neighbours, 5 m jitter)
#   at 110-130 m holding one heading (+-10 deg), rather than UAVs strewn over a box: neighbours
#   see the same ground and the UAVs ahead of them, and the ranged triangles are rigid where a
#   square grid's squares shear (kind: grid measures 2x the error at 100 UAVs).
# - UWB ranging is scheduled: each UAV polls its 3 nearest UAVs (a pair is ranged when either
#   polls the other; about 3.7 ranges per UAV, Table I's sparsity) within the radio's 100 m.
#   Two-way ranging costs air time per exchange, so a UAV ranging at the camera rate polls a
#   few partners, not everyone in range (sensors.uwb.partners).
# - A common lens: fx 480 is a 90 deg horizontal (59 deg vertical) field of view, pitched 20 deg
#   down so the image holds both the ground ahead and UAVs at about the same altitude.
# - Detection up to 50 m: a 1 m airframe (a 900 mm-class multirotor with propellers) is 10 px
#   wide there at fx 480; 2 px centre noise, 5 % misses.
# - RIPPLE's layers are hops over the measurement neighbours (section V-B3's N(i)), so a compact
#   formation still has several layers although every UAV hears every other over the radio.
# Edge counts against Table I and how many UAVs the measurements determine:
#   python tools/calibrate_edges.py scenarios/paper-100.yaml --seeds 1 2 3 4 --observability
# The sparse formation (unit-disk ranging over a wide box) is scenarios/sparse-{20,100}.yaml.
# The synthetic-landmark front end runs the same geometry with
#   --set sensors.common_view.front_end=synthetic
name: paper-100
description: 100 UAVs in formation flight, paper section VI-A sensors, rendered images + ORB, every UAV determined.
seed: 1
n_uavs: 100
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
    front_end: rendered
    n_features: 1000
    min_matches: 15
network: {comm_range_m: 100, loss: 0.0, latency_ms: 1.0, bitrate_bps: 2.0e6}
estimation: {scheme: ripple, model: pbm, max_rounds: 60, stop_rel_tol: 1.0e-3}
