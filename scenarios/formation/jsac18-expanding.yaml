# The 2018 paper's tracking regime (section VII-C, Fig. 9), for `uavrel paper jsac18-*` and
# `uavrel formation bench tracking --regime scenarios/formation/jsac18-expanding.yaml`.
# Motion: every slot each UAV draws a new random velocity and reaches it by a constant
# acceleration over the slot (uavrel/formation/generate.py, ExpandingConfig): a random walk,
# so the swarm spreads diffusively from its small start and the range graph thins out slowly.
kind: expanding
# "30 UAVs are deployed randomly in a small space" (VII-C); Fig. 8's caption says 50 UAVs,
# the text and Tables III-IV say 30.
n: 30
# "prevent them leaving the prescribed area, which is a 100 m x 100 m x 100 m space".
cube_m: 100.0
# "a small space" (size not given): a 20 m cube at the centre, so at R = 45 and 55 m the
# graph starts complete (every pair within 35 m), as "at the beginning ... the networks are
# well-connected" (VII-C 3).
start_cube_m: 20.0
# "we run experiments for 100 time slots" (VII-C 3).
slots: 100
# Slot length: not given. Chosen from the expansion the paper describes, not from any error:
# Fig. 9(b) shows the swarm still expanding at t = 100 and Fig. 9(c) "much sparser" at t = 200.
# With this motion the mean degree at R = 45 m is 29 / 17.9 / 11.6 at slots 0 / 100 / 200
# with dt = 0.25 s (still falling at 100, lower at 200), but 9.0 / 7.8 with dt = 0.4 s and
# 7.7 / 7.9 with dt = 1 s (the cube is full by slot 100 or 25: no expansion left to see).
# 0.25 s is a 4 Hz update, within the 10 Hz UWB rate of section I. Table IV's title says
# "50-100 seconds", which would make dt = 1 s; that reading contradicts Fig. 9.
dt_s: 0.25
# "each UAV begins to move randomly in each time slot, with the speed between 0 m/s and 20 m/s".
min_speed_mps: 0.0
max_speed_mps: 20.0
# "We control all UAVs to prevent collision": pairs closer than this are pushed apart
# (the only uncommanded part of the motion).
min_sep_m: 2.0
