<!--
  RoboRacer (F1/10) car for sbamp-twin.

  Numbers are f1tenth_gym's vehicle defaults unless noted (the same values live in
  sbamp_twin/params.py: CarParams); keep the two in sync.

  Frames
  - base_link (the root body, a free joint) sits on the ground plane under the centre of
    the REAR AXLE: the reference point of the kinematic bicycle model (REP 105 / messages.py).
    x forward, y left, z up.
  - site "lidar": 0.275 m ahead of base_link (f1tenth_gym_ros racecar URDF), 0.12 m up.

  Geom groups and collision bits (project-wide contract, see sim/world.py)
  - group 2: visual geoms, contype=0 conaffinity=0 (never collide, no mass).
  - group 3: collision geoms. The lidar casts with geomgroup [1,0,0,0,0,0] so it never
    sees the car (or the floor, group 1).
  - chassis box: contype=2 conaffinity=1. World geoms (walls, obstacles, floor) use
    contype=1, so chassis-world contacts happen (world.contype & chassis.conaffinity = 1),
    while chassis-wheel never does.
  - tyres: contype=4 conaffinity=0. Only the floor carries conaffinity bit 4 (the world
    adds it to the track's floor), so tyres touch the floor and nothing else; the chassis
    box (the 0.58 x 0.31 m footprint) is what hits walls and obstacles.

  Tyres are spheres of the wheel radius with condim 1: frictionless contacts, one point per
  wheel. MuJoCo gives the normal loads (a touch sensor per wheel reports them); all tangential
  tyre forces come from sim/tyre_forces.py (Pacejka, combined slip), applied to base_link at
  the contact points each step. The wheels have no spin joints: their spin is the tyre
  model's own state (4WD drivetrain, open differentials). The visual wheels are cylinders
  0.045 m wide.

  Actuation (driven by sim/tyre_forces.py through sim/world.py):
  - steer_left / steer_right: position servos on the two steering hinges; the tyre model
    turns the lagged bicycle angle delta into Ackermann wheel angles
    tan(d) = L / (R -+ track/2).
  - mass, CG and yaw inertia of the chassis are set from the car profile
    (models/cars/*.yaml) when the world is composed; the numbers below are f1tenth_gym's.
  Collision sensing (contact sensors on the chassis) is added by world.py once the car is
  attached to a track, since it refers to the track's floor.
-->
<mujoco model="roboracer">
  <compiler angle="radian" autolimits="true"/>
  <!-- Standalone use only: sim/world.py sets the timestep and integrator on the composed
       world. 1 ms, implicitfast: stable with stiff servos at low cost. -->
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="rr_visual">
      <geom group="2" contype="0" conaffinity="0" density="0" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="rr_chassis">
      <geom group="3" contype="2" conaffinity="1" density="0" rgba="0.8 0.3 0.2 0.3"/>
    </default>
    <default class="rr_tyre">
      <!-- frictionless (condim 1, and priority 1 so the floor's condim does not win):
           the tyre model makes the tangential forces -->
      <geom type="sphere" size="0.05" group="3" contype="4" conaffinity="0" condim="1" priority="1"
            density="0" rgba="0.1 0.1 0.1 0.3"/>
    </default>
    <default class="rr_touch">
      <!-- encloses the tyre's contact point: the touch sensor sums its normal force -->
      <site type="sphere" size="0.06" group="4"/>
    </default>
    <default class="rr_steer">
      <!-- Steering hinge range: the bicycle angle is limited to +-0.4189 rad (f1tenth_gym
           s_max) by world.py; with Ackermann geometry the INNER wheel then turns
           atan(L tan(0.4189) / (L - track/2 tan(0.4189))) = 0.4955 rad, so the hinges
           allow +-0.50 rad. The armature models the servo's reflected inertia and keeps
           the stiff position servo stable at 1 ms. -->
      <joint type="hinge" axis="0 0 1" range="-0.50 0.50" armature="0.002" damping="0.01"/>
    </default>
  </default>

  <worldbody>
    <!-- A floor for standalone use; tracks bring their own (world.py drops this one). -->
    <geom name="floor" type="plane" size="10 10 0.1" group="1" contype="1" conaffinity="5"
          friction="1.0 0.005 0.0001" rgba="0.6 0.6 0.6 1"/>
    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true"/>

    <body name="base_link" pos="0 0 0">
      <freejoint name="base_free"/>
      <!-- Chassis (sprung) mass: 3.74 kg total (f1tenth_gym m) minus 4 wheels x 0.08 kg
           and 2 knuckles x 0.01 kg = 3.40 kg. Its centre is placed so the WHOLE car's CG
           lies lr = 0.17145 m ahead of the rear axle (f1tenth_gym lr) at h = 0.074 m
           (f1tenth_gym h): x = 0.17111, z = 0.0764. Its yaw inertia 0.03188 kg m^2 makes
           the whole car's I_z = 0.04712 kg m^2 about the CG (f1tenth_gym I_z); roll/pitch
           inertias keep a 0.58 x 0.31 x 0.1 box's proportions. -->
      <inertial pos="0.17111 0 0.0764" mass="3.40" diaginertia="0.00782 0.02553 0.03188"/>
      <!-- Collision footprint: 0.58 x 0.31 m (f1tenth_gym length, width), centred on the
           CG: the rear bumper is 0.29 - 0.17145 = 0.11855 m behind the rear axle. Bottom at
           3 cm (ground clearance), top at 13 cm. -->
      <geom name="chassis" class="rr_chassis" type="box" size="0.29 0.155 0.05"
            pos="0.17145 0 0.08"/>
      <geom name="body_visual" class="rr_visual" type="box" size="0.24 0.10 0.03"
            pos="0.17145 0 0.08" rgba="0.85 0.2 0.15 1"/>
      <geom name="lidar_visual" class="rr_visual" type="cylinder" size="0.03 0.025"
            pos="0.275 0 0.12"/>
      <!-- SICK TIM781 mount: 0.275 m ahead of base_link (f1tenth_gym_ros), 0.12 m up. -->
      <site name="lidar" pos="0.275 0 0.12" size="0.01"/>

      <!-- Rear axle at x = 0 (base_link), track width 0.26 m (F1/10 Traxxas chassis,
           CarParams.track_width), wheel radius 0.05 m. -->
      <body name="rear_left_wheel" pos="0 0.13 0.05">
        <!-- 0.08 kg wheel: I_spin = m r^2 / 2, I_diam = m (3 r^2 + w^2) / 12 -->
        <inertial pos="0 0 0" mass="0.08" diaginertia="6.35e-5 1.0e-4 6.35e-5"/>
        <geom name="rear_left_tyre" class="rr_tyre"/>
        <site name="rear_left_touch" class="rr_touch"/>
        <geom class="rr_visual" type="cylinder" size="0.05 0.0225" quat="0.7071068 0.7071068 0 0"/>
      </body>
      <body name="rear_right_wheel" pos="0 -0.13 0.05">
        <inertial pos="0 0 0" mass="0.08" diaginertia="6.35e-5 1.0e-4 6.35e-5"/>
        <geom name="rear_right_tyre" class="rr_tyre"/>
        <site name="rear_right_touch" class="rr_touch"/>
        <geom class="rr_visual" type="cylinder" size="0.05 0.0225" quat="0.7071068 0.7071068 0 0"/>
      </body>

      <!-- Front axle at x = L = lf + lr = 0.15875 + 0.17145 = 0.3302 m (f1tenth_gym).
           The knuckles carry no geom, so they need an inertial (FIELD-NOTES). -->
      <body name="front_left_knuckle" pos="0.3302 0.13 0.05">
        <joint name="front_left_steer" class="rr_steer"/>
        <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
        <body name="front_left_wheel">
            <inertial pos="0 0 0" mass="0.08" diaginertia="6.35e-5 1.0e-4 6.35e-5"/>
          <geom name="front_left_tyre" class="rr_tyre"/>
        <site name="front_left_touch" class="rr_touch"/>
          <geom class="rr_visual" type="cylinder" size="0.05 0.0225"
                quat="0.7071068 0.7071068 0 0"/>
        </body>
      </body>
      <body name="front_right_knuckle" pos="0.3302 -0.13 0.05">
        <joint name="front_right_steer" class="rr_steer"/>
        <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
        <body name="front_right_wheel">
            <inertial pos="0 0 0" mass="0.08" diaginertia="6.35e-5 1.0e-4 6.35e-5"/>
          <geom name="front_right_tyre" class="rr_tyre"/>
        <site name="front_right_touch" class="rr_touch"/>
          <geom class="rr_visual" type="cylinder" size="0.05 0.0225"
                quat="0.7071068 0.7071068 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Steering hinges: kp 200 N m/rad with kv 1.3 N m s/rad is near critical damping
         for the knuckle + wheel + armature inertia (~2.1e-3 kg m^2): ~6 ms lag, small
         next to the servo's own first-order lag (the profile's steering time constant,
         applied by the tyre kernel to the set point). -->
    <position name="steer_left" joint="front_left_steer" kp="200" kv="1.3"
              ctrlrange="-0.50 0.50" forcerange="-5 5"/>
    <position name="steer_right" joint="front_right_steer" kp="200" kv="1.3"
              ctrlrange="-0.50 0.50" forcerange="-5 5"/>
  </actuator>

  <sensor>
    <touch name="front_left_load" site="front_left_touch"/>
    <touch name="front_right_load" site="front_right_touch"/>
    <touch name="rear_left_load" site="rear_left_touch"/>
    <touch name="rear_right_load" site="rear_right_touch"/>
  </sensor>

</mujoco>
