"""The car's vehicle model on a composed world: profile -> MJCF masses, and the state of
the tyre / drivetrain / steering kernel (``sim/tyre_forces.py``).

``apply_profile`` edits the car spec before it is attached (mass, centre of mass and yaw
inertia of the chassis so that the whole car matches the profile); ``VehicleModel`` holds
the kernel's state for one compiled world and steps it.
"""

from __future__ import annotations

import math
from typing import TypeVar

import mujoco
import numpy as np

from sbamp_twin.sim import tyre_forces as tf
from sbamp_twin.sim.car_profile import CarProfile, ProfileError

WHEELS = ("front_left", "front_right", "rear_left", "rear_right")
_T = TypeVar("_T")
V_EPS = 0.5  # m/s, slip denominators never fall below this (standstill is not singular)


def apply_profile(car: mujoco.MjSpec, profile: CarProfile) -> None:
    """Build the car spec to the profile: wheels, footprint and lidar where ``chassis`` puts
    them (``place_chassis``), then the chassis inertial so the whole car has the profile's
    mass, its CG at ``profile.lr`` ahead of the rear axle, and its yaw inertia."""
    place_chassis(car, profile)
    model = car.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base_link")
    lr = profile.lr
    others = [b for b in range(1, model.nbody) if b != base]
    m_rest = float(sum(model.body_mass[b] for b in others))
    m_chassis = profile.mass - m_rest
    if m_chassis <= 0.1:
        raise ProfileError(f"car profile {profile.name!r}: field 'mass': {profile.mass} kg "
                           f"leaves no chassis over the {m_rest:.2f} kg of wheels and knuckles")
    x_rest = float(sum(model.body_mass[b] * data.xipos[b][0] for b in others))
    x_chassis = (profile.mass * lr - x_rest) / m_chassis
    iz_rest = float(sum(model.body_inertia[b][2] + model.body_mass[b]
                        * ((data.xipos[b][0] - lr) ** 2 + data.xipos[b][1] ** 2)
                        for b in others))
    iz_chassis = profile.yaw_inertia - iz_rest - m_chassis * (x_chassis - lr) ** 2
    if iz_chassis <= 1e-5:
        raise ProfileError(f"car profile {profile.name!r}: field 'yaw_inertia': "
                           f"{profile.yaw_inertia} kg m^2 is below what the wheels alone give")
    body = car.body("base_link")
    old_mass = float(body.mass)
    ix, iy, _ = (float(v) for v in body.inertia)
    scale = m_chassis / old_mass
    body.mass = m_chassis
    body.ipos = [x_chassis, 0.0, float(body.ipos[2])]
    ix, iy = ix * scale, iy * scale
    iy = max(iy, 1.001 * iz_chassis - ix)  # a physical body: I_x + I_y >= I_z
    body.inertia = [ix, iy, iz_chassis]


def place_chassis(car: mujoco.MjSpec, profile: CarProfile) -> None:
    """Move the car spec's wheels, tyres, chassis box and lidar to ``profile.chassis`` and
    open the steering hinges to the inner wheel's angle at ``steering.max_angle``."""
    c = profile.chassis
    half, r = 0.5 * c.track_width, c.wheel_radius
    axles = {"rear_left_wheel": (0.0, half), "rear_right_wheel": (0.0, -half),
             "front_left_knuckle": (c.wheelbase, half),
             "front_right_knuckle": (c.wheelbase, -half)}
    for name, (x, y) in axles.items():
        _named(car.body(name), name).pos = [x, y, r]
    for wheel in WHEELS:
        _named(car.geom(wheel + "_tyre"), wheel + "_tyre").size[0] = r
        _named(car.site(wheel + "_touch"), wheel + "_touch").size[0] = r + 0.01
        for geom in car.body(wheel + "_wheel").geoms:  # the visual wheel
            if geom.type == mujoco.mjtGeom.mjGEOM_CYLINDER:
                geom.size[0] = r
    chassis = _named(car.geom("chassis"), "chassis")
    old_half = np.array(chassis.size[:2], dtype=float)
    chassis.size[:2] = [0.5 * c.length, 0.5 * c.width]
    chassis.pos[0] = c.footprint_x
    body = car.geom("body_visual")
    if body is not None:  # the painted body keeps its proportions to the footprint
        body.size[:2] = np.array(body.size[:2]) * (np.array(chassis.size[:2]) / old_half)
        body.pos[0] = c.footprint_x
    _named(car.site("lidar"), "lidar").pos = [c.lidar_x, 0.0, c.lidar_z]
    lidar = car.geom("lidar_visual")
    if lidar is not None:
        lidar.pos = [c.lidar_x, 0.0, c.lidar_z]
    inner = profile.inner_wheel_angle() + 0.005
    for side in ("left", "right"):
        joint = _named(car.joint(f"front_{side}_steer"), f"front_{side}_steer")
        if inner > joint.range[1]:
            joint.range = [-inner, inner]
        act = _named(car.actuator(f"steer_{side}"), f"steer_{side}")
        if inner > act.ctrlrange[1]:
            act.ctrlrange = [-inner, inner]


def _named(element: _T | None, name: str) -> _T:
    if element is None:
        raise ProfileError(f"the car model has no element {name!r} to place from the profile")
    return element


class VehicleModel:
    """Tyre, drivetrain and steering state of one world; ``step`` runs the kernel once."""

    def __init__(self, model: mujoco.MjModel, profile: CarProfile, prefix: str,
                 wheel_radius: float, wheelbase: float, half_track: float,
                 physics_dt: float) -> None:
        self.profile = profile
        obj = mujoco.mjtObj

        def ident(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, prefix + name)
            if i < 0:
                raise ProfileError(f"the car model has no {kind.name} {name!r}")
            return int(i)

        f = np.zeros(tf.SIZE)
        dt = physics_dt
        drive = profile.drivetrain
        f[tf.MU], f[tf.RADIUS], f[tf.WHEEL_INERTIA] = profile.mu, wheel_radius, drive.wheel_inertia
        # speed loop: the car (m r^2 reflected on the wheels) settles in speed_time_constant
        f[tf.SPEED_GAIN] = profile.mass * wheel_radius**2 / drive.speed_time_constant
        # torque limits that give the profile's accelerations to the car and its wheels
        moving = profile.mass + 4.0 * drive.wheel_inertia / wheel_radius**2
        f[tf.TORQUE_DRIVE] = moving * drive.max_accel * wheel_radius
        f[tf.TORQUE_BRAKE] = moving * drive.max_decel * wheel_radius
        f[tf.V_EPS], f[tf.DT] = V_EPS, dt
        f[tf.CENTER_COUPLING] = drive.center_coupling
        tau = profile.steering.time_constant
        f[tf.STEER_BLEND] = 1.0 if tau <= 0.0 else -math.expm1(-dt / tau)
        f[tf.WHEELBASE], f[tf.HALF_TRACK] = wheelbase, half_track
        t = profile.tyres
        for k, c in enumerate((t.front, t.rear, t.longitudinal)):
            f[tf.CURVES + 5 * k:tf.CURVES + 5 * k + 5] = c.as_array()
        base = ident(obj.mjOBJ_BODY, "base_link")
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        rot = data.xmat[base].reshape(3, 3)
        for i, wheel in enumerate(WHEELS):  # the ground point under each wheel centre
            g = ident(obj.mjOBJ_GEOM, wheel + "_tyre")
            local = rot.T @ (data.geom_xpos[g] - data.xpos[base])
            f[tf.POINTS + 3 * i:tf.POINTS + 3 * i + 3] = (local[0], local[1], 0.0)
        f[tf.IPOS:tf.IPOS + 3] = model.body_ipos[base]
        ix = np.zeros(tf.I_SIZE, dtype=np.int64)
        free = ident(obj.mjOBJ_JOINT, "base_free")
        ix[tf.I_FREE_Q], ix[tf.I_FREE_V] = model.jnt_qposadr[free], model.jnt_dofadr[free]
        ix[tf.I_BODY] = base
        ix[tf.I_STEER_L] = model.jnt_qposadr[ident(obj.mjOBJ_JOINT, "front_left_steer")]
        ix[tf.I_STEER_R] = model.jnt_qposadr[ident(obj.mjOBJ_JOINT, "front_right_steer")]
        for i, wheel in enumerate(WHEELS):
            ix[tf.I_TOUCH + i] = model.sensor_adr[ident(obj.mjOBJ_SENSOR, wheel + "_load")]
        self.f, self.ix = f, ix
        self.base_body = base
        self.reset()

    def reset(self) -> None:
        """Wheels stopped, steering centred, set points zero."""
        f = self.f
        f[tf.OMEGA:tf.OMEGA + 4] = 0.0
        f[tf.OMEGA_REF] = f[tf.DELTA_REF] = f[tf.DELTA_LAG] = 0.0
        f[tf.OUT_FX:tf.OUT_FZ + 4] = 0.0

    def set_targets(self, speed: float, delta: float) -> None:
        """Speed set point of the VESC loop (m/s) and the bicycle angle before the lag."""
        self.f[tf.OMEGA_REF] = speed / self.f[tf.RADIUS]
        self.f[tf.DELTA_REF] = delta

    def set_delta(self, delta: float) -> None:
        self.f[tf.DELTA_REF] = delta

    def set_speed(self, speed: float) -> None:
        self.f[tf.OMEGA_REF] = speed / self.f[tf.RADIUS]

    def stop_wheels(self) -> None:
        self.f[tf.OMEGA:tf.OMEGA + 4] = 0.0

    @property
    def delta(self) -> float:
        """The steering servo's bicycle angle now (after the first-order lag)."""
        return float(self.f[tf.DELTA_LAG])

    @property
    def wheel_speeds(self) -> np.ndarray:
        """Spin rates (rad/s) of FL, FR, RL, RR."""
        return self.f[tf.OMEGA:tf.OMEGA + 4].copy()

    def tyre_forces(self) -> dict[str, np.ndarray]:
        """Last step, per wheel (FL, FR, RL, RR), in each wheel's frame: longitudinal and
        lateral force (N), slip ratio, slip angle (rad), normal load (N)."""
        f = self.f
        return {"fx": f[tf.OUT_FX:tf.OUT_FX + 4].copy(), "fy": f[tf.OUT_FY:tf.OUT_FY + 4].copy(),
                "slip_ratio": f[tf.OUT_KAPPA:tf.OUT_KAPPA + 4].copy(),
                "slip_angle": f[tf.OUT_ALPHA:tf.OUT_ALPHA + 4].copy(),
                "fz": f[tf.OUT_FZ:tf.OUT_FZ + 4].copy()}
