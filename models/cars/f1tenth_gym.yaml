# f1tenth_gym's single-track vehicle defaults (f1tenth/f1tenth_gym, its params dict):
# linear tyres F_y = mu C_S F_z alpha, mass 3.74 kg, I_z 0.04712, l_f 0.15875, l_r 0.17145,
# a_max 9.51 m/s^2, no steering lag (only the 3.2 rad/s rate limit).
name: f1tenth_gym
mass: 3.74
yaw_inertia: 0.04712
front_axle_load: 0.51923
mu: 1.0489
tyres:
  front: {model: linear, B: 4.718}
  rear: {model: linear, B: 5.4562}
  longitudinal: {model: pacejka, B: 12.0, C: 1.9, D: 1.0, E: 0.97}
steering:
  time_constant: 0.0
drivetrain:
  max_accel: 9.51
  max_decel: 9.51
  speed_time_constant: 0.01
  wheel_inertia: 1.0e-4
  center_coupling: 0.1
sources:
  chassis: "f1tenth_gym's geometry: l_f + l_r, length, width (the project's chassis, CarParams' defaults); lidar 0.275 m ahead (f1tenth_gym_ros racecar URDF)"
  steering.max_angle: "f1tenth_gym s_max (the default)"
  steering.max_rate: "f1tenth_gym sv_max (the default)"
  drivetrain.max_speed: "f1tenth_gym v_max, v_min (the defaults)"
  tyres.front: "f1tenth_gym C_Sf = 4.718 (1/rad, per unit load); linear, saturating at mu F_z here"
  tyres.rear: "f1tenth_gym C_Sr = 5.4562"
  tyres.longitudinal: "f1tenth_gym has no longitudinal tyre: Pacejka's generic dry-road shape, D = 1"
  mass: "f1tenth_gym m"
  yaw_inertia: "f1tenth_gym I_z"
  front_axle_load: "f1tenth_gym l_r / (l_f + l_r) = 0.17145 / 0.3302"
  mu: "f1tenth_gym mu"
  steering.time_constant: "f1tenth_gym: none (rate limit sv_max only)"
  drivetrain.max_accel: "f1tenth_gym a_max"
