# Racing: laps of the generated race circuit (models/tracks/race_circuit.*, ~109 m,
# 3.5 m wide, a 3 m hairpin) at a nominal 4.5 m/s. Both arms follow the speed profile of the
# car profile's g-g limits along their plan; metrics.json has per-lap times, mean and max
# speed, max lateral acceleration, AEB episodes and minimum clearance (``laps``).
# The speeds 2-7 m/s: scenarios/race_circuit_speeds.yaml (a sweep of this scenario).
name: race_circuit_laps
description: Laps of the race circuit at racing speed, lap metrics per lap.
track: race_circuit
arm: sbamp
duration_s: 80.0
seed: 0
nominal_speed: 4.5
safety: {max_speed: 8.0}
record: {rerun: false, mcap: false}
sweep:
  trials: 1
