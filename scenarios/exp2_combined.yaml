# Experiment 2d: a combined large translation and rotation in the 5 m x 2 m corridor.
name: exp2_combined
description: Back 0.8 m, right 0.3 m and rotated -57 deg, in the 5 m x 2 m corridor.
track: corridor_5x2
arm: sbamp
duration_s: 16.0
seed: 0
nominal_speed: 1.0
disturbances:
  - kind: teleport
    at: 1.5
    trigger: before_planning_cycle
    dx: -0.8
    dy: -0.3
    dtheta: -1.0
recovery: {distance_m: 0.4, progress_m: 0.5, timeout_s: 12.0}
record: {rerun: true, mcap: true}  # run alone it records; a sweep records only with --record
sweep:
  trials: 5
