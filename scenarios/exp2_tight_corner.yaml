# Experiment 2c: tight corners. Two boxes appear from opposite walls of the 5 m x 2 m
# corridor and make an S-bend whose free band (after inflation) is ~0.5 m wide; the car
# must commit to the waypoint it can reach and not cut the corners.
name: exp2_tight_corner
description: An S-bend of two wall blocks in the 5 m x 2 m corridor.
track: corridor_5x2
arm: sbamp
duration_s: 16.0
seed: 0
nominal_speed: 0.8
disturbances:
  - kind: spawn_obstacle
    at: 0.0
    name: block_south
    shape: box
    pose: {x: 1.7, y: -0.5, theta: 0.0}
    size: [0.1, 0.5]
  - kind: spawn_obstacle
    at: 0.0
    name: block_north
    shape: box
    pose: {x: 3.4, y: 0.5, theta: 0.0}
    size: [0.1, 0.5]
recovery: {distance_m: 1.0, progress_m: 3.0, timeout_s: 15.0}
record: {rerun: true, mcap: true}  # run alone it records; a sweep records only with --record
sweep:
  trials: 5
