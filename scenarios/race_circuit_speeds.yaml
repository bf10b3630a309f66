# Racing: the race circuit at nominal speeds 2-7 m/s, both arms, one seed each, lap
# metrics in every trial's metrics.json (docs/racing.md has the results).
name: race_circuit_speeds
description: Race circuit laps at nominal speeds 2-7 m/s, both arms.
track: race_circuit
arm: sbamp
duration_s: 75.0
seed: 0
nominal_speed: 4.0
safety: {max_speed: 8.0}
record: {rerun: false, mcap: false}
sweep:
  trials: 1
  arms: [sbamp, rrt_pure_pursuit]
  parameter: nominal_speed
  values: [2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
  label: nominal speed (m/s)
