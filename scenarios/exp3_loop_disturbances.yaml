# Experiment 3: the indoor loop (straightaways, tight 90 deg turns, a cluttered
# corridor) with 20 random translational and rotational disturbances in one run.
name: exp3_loop_disturbances
description: Indoor loop, 20 random lateral / heading disturbances, recovery rate.
track: indoor_loop
arm: sbamp
duration_s: 175.0
seed: 0
nominal_speed: 1.0
campaign:
  count: 20
  start_s: 6.0
  min_spacing_s: 6.5
  max_spacing_s: 9.0
  kinds: [translation, rotation]
  translation_m: [0.3, 0.7]
  rotation_rad: [0.4, 1.2]
recovery: {distance_m: 0.5, progress_m: 0.5, timeout_s: 8.0}
record: {rerun: true, mcap: true}  # run alone it records; a sweep records only with --record
sweep:
  trials: 5
