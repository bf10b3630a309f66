# Experiment 1 with the authors' planner budget: 10 RRT* iterations per cycle, step 1 m,
# goal bias 0.9, no tree reuse, no shortcutting or informed sampling (their public code's
# settings), to check whether the paper's RRT* degradation comes from the budget.
# `sbamp-twin sweep scenarios/exp1_authors_budget.yaml --out runs/exp1_authors_budget`
name: exp1_authors_budget
description: Exp. 1 (lateral teleport dd) with a 10-iteration, no-reuse RRT* budget.
track: straightaway
start: {x: 1.0, y: 0.0, theta: 0.0}
arm: sbamp
duration_s: 16.0
seed: 0
nominal_speed: 1.0
planner:
  max_iterations: 10
  step_size: 1.0
  goal_bias: 0.9
  reuse_tree: false
  shortcut: false
  informed: false
disturbances:
  - kind: teleport
    at: 6.0
    trigger: before_planning_cycle
    dy: 2.25
recovery: {distance_m: 0.5, progress_m: 0.5, timeout_s: 10.0, window_s: 4.0}
record: {rerun: true, mcap: true}  # run alone it records; a sweep records only with --record
sweep:
  trials: 10
  arms: [sbamp, rrt_pure_pursuit]
  parameter: disturbances.0.dy
  values: [2.25, 2.45, 2.75]
  label: lateral teleport dd (m)
