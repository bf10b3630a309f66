# Experiment 1 of the paper: replanning / command rate against a lateral teleport of
# dd in [2.25, 2.75] m on a straightaway at 1 m/s, just before a planning cycle, N = 20
# trials per displacement, for SBAMP and for RRT* with pure pursuit.
# `sbamp-twin sweep scenarios/exp1_lateral_teleport.yaml --out runs/exp1`
name: exp1_lateral_teleport
description: Lateral teleport of dd m just before a planning cycle, straightaway, 1 m/s.
track: straightaway
start: {x: 1.0, y: 0.0, theta: 0.0}
arm: sbamp
duration_s: 16.0
seed: 0
nominal_speed: 1.0
disturbances:
  - kind: teleport
    at: 6.0
    trigger: before_planning_cycle
    dy: 2.25
recovery: {distance_m: 0.5, progress_m: 0.5, timeout_s: 10.0, window_s: 4.0}
record: {rerun: true, mcap: true}  # run alone it records; a sweep records only with --record
sweep:
  trials: 20
  arms: [sbamp, rrt_pure_pursuit]
  parameter: disturbances.0.dy
  values: [2.25, 2.35, 2.45, 2.55, 2.65, 2.75]
  label: lateral teleport dd (m)
