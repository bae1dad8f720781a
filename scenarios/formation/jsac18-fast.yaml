# The fast, wall-bounded regime (uavrel/formation/generate.py, MotionConfig): kept as a named
# alternative to the paper's expanding swarm (jsac18-expanding.yaml). The swarm spans about
# 90 m by slot 5 and each UAV moves about 12 m per slot, so the range graph is sparse almost
# from the start and a constant-velocity prediction from the true past states is about 4 m off.
kind: fast
n: 30
cube_m: 100.0
# start cube at the centre; the UAVs leave it within a few slots at up to 20 m/s
start_cube_m: 30.0
slots: 100
# one slot per second, Table IV's "50-100 seconds" read literally
dt_s: 1.0
max_speed_mps: 20.0
# white acceleration per axis: Definition 1's motion noise (constant velocity + noise)
sigma_a_mps2: 1.0
min_sep_m: 2.0
# a soft wall: within wall_margin_m of a face an inward acceleration grows up to wall_accel_mps2
wall_margin_m: 25.0
wall_accel_mps2: 8.0
