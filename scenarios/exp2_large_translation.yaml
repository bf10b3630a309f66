# Experiment 2a: a large translational jump in the 5 m x 2 m corridor (back and to the side).
name: exp2_large_translation
description: Large translation (back 1.2 m, left 0.6 m) in the 5 m x 2 m corridor.
track: corridor_5x2
arm: sbamp
duration_s: 14.0
seed: 0
nominal_speed: 1.0
disturbances:
  - kind: teleport
    at: 1.5
    trigger: before_planning_cycle
    dx: -1.2
    dy: 0.6
recovery: {distance_m: 0.4, progress_m: 0.5, timeout_s: 10.0}
record: {rerun: true, mcap: true}  # run alone it records; a sweep records only with --record
sweep:
  trials: 5
  parameter: disturbances.0.dy
  values: [-0.6, -0.3, 0.3, 0.6]
  label: lateral component of the jump (m)
