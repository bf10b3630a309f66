# Default car profile: ForzaETH's F1TENTH car "NUC2", identified on the real car.
# Source: ForzaETH race_stack, stack_master/config/NUC2/NUC2_pacejka.yaml (lateral Pacejka
# tyres, mass, yaw inertia, l_f 0.162 / l_r 0.145, steering time constant) and
# system_identification/id_analyser/models/NUC2/ggv_glc_pacejka.csv (ax_max 9.1 m/s^2 at
# standstill). The project's chassis geometry (wheelbase 0.3302 m, track 0.26 m, wheel
# radius 0.05 m, models/roboracer.xml) is kept; the NUC2 axle load split
# l_r / (l_f + l_r) = 0.145 / 0.307 is applied to it.
name: forzaeth_nuc2
mass: 3.54
yaw_inertia: 0.05797
front_axle_load: 0.4723
mu: 1.0
tyres:
  front: {model: pacejka, B: 4.7985, C: 2.1640, D: 0.6502, E: 0.3732}
  rear: {model: pacejka, B: 20.0, C: 1.5, D: 0.6184, E: 0.0}
  longitudinal: {model: pacejka, B: 12.0, C: 1.9, D: 1.0, E: 0.97}
steering:
  time_constant: 0.158
drivetrain:
  max_accel: 9.1
  max_decel: 9.1
  speed_time_constant: 0.01
  wheel_inertia: 1.0e-4
  center_coupling: 0.1
sources:
  chassis: "the project's F1/10 Traxxas chassis (models/roboracer.xml: f1tenth_gym's geometry, CarParams' defaults); the NUC2's own l_f + l_r = 0.307 m is not used, its load split is"
  steering.max_angle: "not in NUC2_pacejka.yaml: f1tenth_gym s_max (the project's default)"
  tyres.front: "race_stack NUC2_pacejka.yaml (C_Pf: B, C, D, E)"
  tyres.rear: "race_stack NUC2_pacejka.yaml (C_Pr: B, C, D, E)"
  tyres.longitudinal: "not identified by ForzaETH: Pacejka's generic dry-road shape (B 10, C 1.9, E 0.97) with D = mu = 1 (the car reaches ax_max 9.1 m/s^2, ggv_glc_pacejka.csv, within it)"
  mass: "race_stack NUC2_pacejka.yaml (m)"
  yaw_inertia: "race_stack NUC2_pacejka.yaml (I_z)"
  front_axle_load: "race_stack NUC2_pacejka.yaml: l_r / (l_f + l_r) = 0.145 / 0.307"
  mu: "race_stack NUC2_pacejka.yaml (mu)"
  steering.time_constant: "race_stack NUC2_pacejka.yaml (steering time constant, s)"
  drivetrain.max_accel: "ggv_glc_pacejka.csv: ax_max 9.1 m/s^2 at standstill"
  drivetrain.max_decel: "assumed equal to max_accel (the VESC brakes through the same motor)"
  drivetrain.speed_time_constant: "assumed: a stiff VESC speed loop (settles in ~0.06 s)"
  drivetrain.wheel_inertia: "0.08 kg wheel of radius 0.05 m, m r^2 / 2 (models/roboracer.xml)"
  drivetrain.center_coupling: "assumed: stand-in for the Traxxas centre drive; transfers torque to a locking axle, negligible scrub in tight turns"
