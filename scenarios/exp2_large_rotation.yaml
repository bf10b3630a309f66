# Experiment 2b: a rotation of up to 90 deg in the 2 m corridor, where the car's turning
# circle does not fit: it must reverse (multi-point turn) to face its goal again.
name: exp2_large_rotation
description: Rotation by dtheta (up to 90 deg) in the 5 m x 2 m corridor.
track: corridor_5x2
arm: sbamp
duration_s: 16.0
seed: 0
nominal_speed: 1.0
disturbances:
  - kind: teleport
    at: 1.5
    trigger: before_planning_cycle
    dtheta: 1.5708
recovery: {distance_m: 0.4, progress_m: 0.5, timeout_s: 12.0}
record: {rerun: true, mcap: true}  # run alone it records; a sweep records only with --record
sweep:
  trials: 5
  parameter: disturbances.0.dtheta
  values: [0.52, 0.79, 1.05, 1.31, 1.5708]
  label: rotation (rad)
