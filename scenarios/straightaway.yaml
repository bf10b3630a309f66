# The default demo: SBAMP on the 40 m straightaway at 1 m/s. A lateral teleport of 2 m
# just before a planning cycle, then an unexpected box on the centerline.
name: straightaway
description: SBAMP on the straightaway with a lateral teleport and an unexpected obstacle.
track: straightaway
arm: sbamp
duration_s: 36.0
seed: 0
nominal_speed: 1.0
disturbances:
  - kind: teleport
    at: 8.0
    trigger: before_planning_cycle
    dy: 2.0
  - kind: spawn_obstacle
    at: 14.0
    name: box
    shape: box
    pose: {x: 22.0, y: 0.1, theta: 0.3}
    size: [0.2, 0.2]
record: {rerun: true, mcap: true, every_n: 1}
