# Safety campaign on the indoor loop: 20 random disturbances per run, cycling through
# lateral and heading teleports and the ten sensor/actuator faults of runtime/faults.py
# (parameters drawn from the seed). sweep.trials seeds x 20 disturbances per arm; with
# campaign_office_floor.yaml, 1,000 disturbances per arm (docs/safety.md).
name: campaign_indoor_loop
description: indoor_loop, 20 random pose disturbances and faults per run; recovery, stops, collisions.
track: indoor_loop
arm: sbamp
duration_s: 186.0
seed: 0
nominal_speed: 1.0
disturbances:
  - kind: fault_campaign
    at: 6.0
    count: 20
    min_spacing_s: 6.5
    max_spacing_s: 9.0
    translation_m: [0.3, 0.7]
    rotation_rad: [0.4, 1.2]
recovery: {distance_m: 0.5, progress_m: 0.5, timeout_s: 8.0}
record: {rerun: false, mcap: false}
sweep:
  trials: 25
