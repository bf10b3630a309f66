# Racing: a campaign of heading and lateral disturbances at 3 m/s on the race circuit
# (teleports keep the body-frame velocity, so the car is thrown sideways at speed).
name: race_circuit_disturbances
description: Race circuit at 3 m/s, 20 random lateral / heading disturbances, recovery rate.
track: race_circuit
arm: sbamp
duration_s: 140.0
seed: 0
nominal_speed: 3.0
campaign:
  count: 20
  start_s: 5.0
  min_spacing_s: 5.5
  max_spacing_s: 7.0
  kinds: [translation, rotation]
  translation_m: [0.3, 0.9]
  rotation_rad: [0.4, 1.2]
recovery: {distance_m: 0.5, progress_m: 0.5, timeout_s: 8.0}
record: {rerun: false, mcap: false}
sweep:
  trials: 5
