# Obstacle avoidance A: an unexpected box appears just right of the centerline ahead of the
# car; the car drifts LEFT around it and rejoins the centerline.
name: obstacle_avoidance_a
description: An unexpected box right of the centerline; the car passes on its left.
track: straightaway
start: {x: 1.0, y: 0.0, theta: 0.0}
arm: sbamp
duration_s: 18.0
seed: 0
nominal_speed: 1.0
disturbances:
  - kind: spawn_obstacle
    at: 3.0
    name: object
    shape: box
    pose: {x: 8.0, y: -0.12, theta: 0.0}
    size: [0.2, 0.2]
recovery: {distance_m: 0.3, progress_m: 6.0, timeout_s: 12.0}
record: {rerun: true, mcap: true}  # run alone it records; a sweep records only with --record
sweep:
  trials: 5
