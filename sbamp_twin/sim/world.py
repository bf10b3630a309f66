"""The simulated world: a track composed with the RoboRacer car, stepped at 1 kHz.

``World`` owns the MuJoCo model and data. It applies Ackermann ``DriveCommand``s through
rate limits to the car's vehicle model (``sim/vehicle.py``: Pacejka tyres with combined
slip, 4WD drivetrain with a VESC-style speed loop, first-order steering servo, parameters
from a car profile ``models/cars/*.yaml``), reports the true pose and twist of
``base_link``, detects collisions of the car with anything but the floor, measures the
clearance to walls and obstacles, and applies run-time disturbances (teleport, push,
obstacles). Only ``sim/`` and ``sensors/`` touch ``world.model`` / ``world.data``;
everything else sees messages.

Composition (``mujoco.MjSpec``): the track spec (TRACK CONTRACT: a ``floor`` plane in geom
group 1, walls ``wall_*``/``box_*`` in group 0 with contype=conaffinity=1) gets the car
attached under the prefix ``car/`` via a frame, its floor gets conaffinity bit 4 (the
tyres' contype, see ``models/roboracer.xml``), and the obstacle slots are added.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from sbamp_twin.errors import SimulationUnstableError, TrackError, UserInputError
from sbamp_twin.messages import DriveCommand, Obstacle, Pose2D, Twist2D, wrap_angle
from sbamp_twin.params import CarParams
from sbamp_twin.sim import step_loop as sl
from sbamp_twin.sim.car_profile import CarProfile, load_profile
from sbamp_twin.sim.config import WorldConfig
from sbamp_twin.sim.model_files import models_dir
from sbamp_twin.sim.mujoco_warnings import install_warning_handler
from sbamp_twin.sim.obstacles import LIDAR_GROUP, ObstaclePool, add_obstacle_slots
from sbamp_twin.sim.vehicle import VehicleModel, apply_profile
from sbamp_twin.sim.wall_culling import (
    WallModel,
    WallSlots,
    add_wall_slots,
    box_walls,
    track_spec_without,
)

install_warning_handler()  # MuJoCo warnings to logging, not MUJOCO_LOG.TXT

# The car beside the tracks: $SBAMP_TWIN_MODELS, the package's data or the checkout's.
CAR_XML = models_dir() / "roboracer.xml"
CAR_PREFIX = "car/"
_TYRE_BIT = 4  # contype of the tyres; only the floor's conaffinity carries it
ORIGIN = Pose2D(0.0, 0.0, 0.0)


def compose(track_xml: str | Path, config: WorldConfig,
            profile: CarProfile | None = None,
            track_spec: mujoco.MjSpec | None = None) -> mujoco.MjSpec:
    """Build the world spec: track + car (prefix ``car/``, masses from ``profile``, default
    ``config.profile``) + obstacle slots. ``track_spec`` replaces the file's own spec (e.g.
    the track without its culled walls)."""
    track_xml = Path(track_xml)
    if not track_xml.is_file():
        raise TrackError(f"track file not found: {track_xml}")
    try:
        spec = track_spec or mujoco.MjSpec.from_file(str(track_xml))
    except ValueError as exc:
        raise TrackError(f"{track_xml}: not a loadable MJCF track: {exc}") from None
    car = mujoco.MjSpec.from_file(str(config.car_xml or CAR_XML))
    # The car file is standalone-loadable: drop its own floor and light before attaching.
    car.delete(car.geom("floor"))
    for light in list(car.lights):
        car.delete(light)
    apply_profile(car, profile or load_profile(config.profile))
    for s in (spec, car):  # equal options on both sides: no attach conflict
        s.option.timestep = config.physics_dt
        s.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    floor = spec.geom("floor")
    if floor is None:
        raise TrackError(
            f"{track_xml}: no plane geom named 'floor' (TRACK CONTRACT: a floor plane in group 1)"
        )
    floor.contype |= 1
    floor.conaffinity |= 1 | _TYRE_BIT
    spec.attach(car, prefix=CAR_PREFIX, frame=spec.worldbody.add_frame())
    add_obstacle_slots(spec, config.obstacle_slots, config.max_obstacle_half_extent,
                       config.obstacle_height)
    for name, geom2 in (("car/chassis_contacts", None), ("car/chassis_floor_contacts", "floor")):
        sensor = spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_CONTACT,
                                 objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=CAR_PREFIX + "chassis")
        if geom2 is not None:
            sensor.reftype = mujoco.mjtObj.mjOBJ_GEOM
            sensor.refname = geom2
        sensor.intprm[:3] = [1, 0, 1]  # data="found", no reduction, num=1
    return spec


class World:
    """A track with the car on it. ``step()`` advances physics by ``physics_dt``.

    The car is the car profile's (``config.profile``: the MJCF car is built to it, and
    ``config.car`` is derived from it unless the config states one). ``car`` (optional)
    replaces ``config.car``: its limits (steering, speed) are used as given, its geometry
    must match the MJCF car (checked). The ramp rates come from ``config.max_accel`` /
    ``config.max_steer_rate``, by default the car's (slowing down at its ``max_decel``).
    """

    def __init__(
        self,
        track_xml: str | Path,
        config: WorldConfig | None = None,
        start: Pose2D = ORIGIN,
        car: CarParams | None = None,
    ) -> None:
        config = config or WorldConfig()
        self.profile: CarProfile = load_profile(config.profile)
        if car is None:
            car = config.car if "car" in config.model_fields_set else self.profile.car_params()
        # Slowing down ramps at the car's braking limit unless the config sets one ramp.
        self._brake_rate = config.max_accel or car.max_decel
        # Fill what the config leaves to the car and the packaged model: one source each.
        self.config = config.replace(
            car=car, car_xml=config.car_xml or CAR_XML,
            max_accel=config.max_accel or car.max_accel,
            max_steer_rate=config.max_steer_rate or car.max_steer_rate)
        self._max_accel: float = self.config.max_accel or car.max_accel
        self._max_steer_rate: float = self.config.max_steer_rate or car.max_steer_rate
        self.track_xml = Path(track_xml)
        self.spec = compose(track_xml, self.config, self.profile)
        names, extents = box_walls(self.spec)
        culled = False
        if len(names) > self.config.cull_walls_above:
            # the walls move to a model of their own; the physics gets slots for the near ones
            bare = track_spec_without(self.track_xml, names)
            if bare is not None:
                culled = True
                self.spec = compose(track_xml, self.config, self.profile, bare)
                add_wall_slots(self.spec, self.config.wall_slots, extents.max(axis=0))
        self.model: mujoco.MjModel = self.spec.compile()
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        m = self.model
        name = self._id
        self._free_q = int(m.jnt_qposadr[name(mujoco.mjtObj.mjOBJ_JOINT, "base_free")])
        self._free_v = int(m.jnt_dofadr[name(mujoco.mjtObj.mjOBJ_JOINT, "base_free")])
        self._steer_q = [int(m.jnt_qposadr[name(mujoco.mjtObj.mjOBJ_JOINT, j)])
                         for j in ("front_left_steer", "front_right_steer")]
        acts = ("steer_left", "steer_right")
        self._act = [name(mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in acts]
        if self._act != [0, 1]:  # the tyre kernel writes ctrl[0..1] directly
            raise TrackError(f"{track_xml}: a track must not define actuators of its own")
        self.base_body = name(mujoco.mjtObj.mjOBJ_BODY, "base_link")
        self.chassis_geom = name(mujoco.mjtObj.mjOBJ_GEOM, "chassis")
        self.lidar_site = name(mujoco.mjtObj.mjOBJ_SITE, "lidar")
        self.floor_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._ctrl = self.data.ctrl  # cached views: re-creating them costs per step
        self._sens = self.data.sensordata
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._xfrc = self.data.xfrc_applied
        # MuJoCo resets the state when it meets NaN or huge values (the run goes on from
        # the initial pose); these counters say it did (checked once per step call)
        self._instability = [self.data.warning[int(w)] for w in (
            mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
            mujoco.mjtWarning.mjWARN_BADQACC)]
        self._hit_adr = [int(m.sensor_adr[name(mujoco.mjtObj.mjOBJ_SENSOR, s)])
                         for s in ("chassis_contacts", "chassis_floor_contacts")]
        # the compiled step loop's state (sim/step_loop.py): set points, collision episode
        # counters and the wall-slot window, in arrays it reads and writes in place
        self._ramp = np.zeros(sl.RAMP_SIZE)
        self._state = np.zeros(sl.STATE_SIZE, dtype=np.int64)
        self._state[sl.ALL_HITS], self._state[sl.FLOOR_HITS] = self._hit_adr
        self._state[sl.FREE_Q] = self._free_q
        self._window = np.zeros(4)  # no wall slots: never stop early (else theirs, below)
        self._addr = (m._address, self.data._address)
        car = self.config.car
        self.vehicle = VehicleModel(m, self.profile, CAR_PREFIX, car.wheel_radius,
                                    car.wheelbase, 0.5 * car.track_width,
                                    self.config.physics_dt)
        self._mat = np.zeros(9)
        self.obstacle_pool = ObstaclePool(m, self.data, self.config.max_obstacle_half_extent,
                                          self.config.obstacle_height)
        self._wall_model: WallModel | None = None
        self._wall_xy_rb: tuple[np.ndarray, np.ndarray] | None = None  # see clearance()
        self.wall_slots: WallSlots | None = None
        if culled:
            self._wall_model = WallModel(str(self.track_xml), m.geom_size[self.chassis_geom])
            self.wall_slots = WallSlots(m, self.data, self._wall_model, self._chassis_reach(),
                                        _CULL_MARGIN)
            self._window = self.wall_slots.window
            self._walls = self._wall_model.static_ids
        else:
            self._walls = self._static_wall_geoms()
        self._check_geometry()
        self._reset_state()
        self.reset(start)

    # -- construction helpers -----------------------------------------------------------
    def _id(self, kind: mujoco.mjtObj, short: str) -> int:
        full = CAR_PREFIX + short
        i = mujoco.mj_name2id(self.model, kind, full)
        if i < 0:
            raise TrackError(f"{self.config.car_xml}: the car model has no {kind.name} {short!r}")
        return int(i)

    def _check_geometry(self) -> None:
        """The Ackermann maths uses ``config.car``: it must describe the MJCF car (built to
        the profile, so only a ``car`` passed by hand can disagree)."""
        m, car = self.model, self.config.car
        body = {n: m.body_pos[self._id(mujoco.mjtObj.mjOBJ_BODY, n)]
                for n in ("rear_left_wheel", "rear_right_wheel", "front_left_knuckle")}
        tyre = m.geom_size[self._id(mujoco.mjtObj.mjOBJ_GEOM, "rear_left_tyre")][0]
        measured = {
            "wheelbase": body["front_left_knuckle"][0] - body["rear_left_wheel"][0],
            "track_width": body["rear_left_wheel"][1] - body["rear_right_wheel"][1],
            "wheel_radius": tyre,
            "lidar_x": m.site_pos[self.lidar_site][0],
        }
        for key, value in measured.items():
            if abs(getattr(car, key) - value) > 1e-4:
                raise UserInputError(
                    f"CarParams.{key} = {getattr(car, key)} does not match the car model "
                    f"{self.config.car_xml} built to car profile {self.profile.name!r} "
                    f"({value:.5f}); the car's geometry comes from its profile (chassis)"
                )

    def _chassis_reach(self) -> float:
        """Bound on how far from the base's origin the chassis (plus contact margins) can
        touch anything: its offset in the base body plus its bounding radius."""
        m, c = self.model, self.chassis_geom
        if int(m.geom_bodyid[c]) != self.base_body:
            raise TrackError("the car's chassis geom must sit in base_link (wall culling)")
        wall_margin = 0.0 if self._wall_model is None else float(
            self._wall_model.model.geom_margin.max(initial=0.0))
        return float(np.linalg.norm(m.geom_pos[c]) + m.geom_rbound[c] + m.geom_margin[c]
                     + wall_margin)

    def _static_wall_geoms(self) -> np.ndarray:
        m = self.model
        ids = [g for g in range(m.ngeom)
               if m.geom_bodyid[g] == 0 and m.geom_group[g] == LIDAR_GROUP
               and int(m.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_PLANE)]
        return np.asarray(ids, dtype=np.int64)

    def _reset_state(self) -> None:
        r, dt = self._ramp, self.config.physics_dt
        r[sl.V_CMD] = 0.0  # commanded rear-axle speed (m/s)
        r[sl.D_CMD] = 0.0  # commanded bicycle steering angle (rad)
        r[sl.V_REF] = 0.0  # ramped speed set point
        r[sl.D_REF] = 0.0  # ramped bicycle angle set point
        r[sl.A_LIM] = self._max_accel * dt
        r[sl.B_LIM] = self._brake_rate * dt
        r[sl.S_LIM] = self._max_steer_rate * dt
        r[sl.RAMPING] = 0.0
        self.vehicle.reset()
        self._steps = 0
        st = self._state
        st[sl.COUNT] = 0  # collision episodes
        st[sl.HIT] = 0  # in contact as of the last step
        st[sl.RELEASE] = max(1, round(self.config.collision_release_s / dt))
        st[sl.FREE] = st[sl.RELEASE]  # steps since the last contact

    # -- commands and stepping ----------------------------------------------------------
    def apply(self, command: DriveCommand) -> None:
        """Latch a drive command; it holds until the next one (the servos ramp toward it).

        Speed and steering are clamped to the car's limits. A positive ``acceleration`` or
        ``steering_angle_velocity`` lowers the ramp rate (ackermann_msgs: 0 = as fast as
        the car can).
        """
        car = self.config.car
        if not (math.isfinite(command.speed) and math.isfinite(command.steering_angle)):
            raise ValueError(f"drive command must be finite, got {command}")
        r = self._ramp
        v_cmd = min(max(command.speed, car.min_speed), car.max_speed)
        d_cmd = min(max(command.steering_angle, -car.max_steer), car.max_steer)
        dt = self.config.physics_dt
        accel, rate = self._max_accel, self._max_steer_rate
        brake = self._brake_rate
        if command.acceleration > 0.0:
            accel = min(accel, command.acceleration)
            brake = min(brake, command.acceleration)
        if command.steering_angle_velocity > 0.0:
            rate = min(rate, command.steering_angle_velocity)
        r[sl.V_CMD], r[sl.D_CMD] = v_cmd, d_cmd
        r[sl.A_LIM], r[sl.B_LIM], r[sl.S_LIM] = accel * dt, brake * dt, rate * dt
        r[sl.RAMPING] = float(r[sl.V_REF] != v_cmd or r[sl.D_REF] != d_cmd)

    def _write_ctrl(self) -> None:
        # the steering servo (first-order lag, Ackermann wheel angles) is the kernel's
        self.vehicle.set_delta(float(self._ramp[sl.D_REF]))
        self.vehicle.set_speed(float(self._ramp[sl.V_REF]))

    def step(self, n: int = 1) -> None:
        """Advance physics by ``n`` steps, checking for collisions at every step.

        A collision episode starts with a contact after at least ``collision_release_s``
        without one, and counts once however long it lasts.
        """
        # one compiled loop (sim/step_loop.py); it returns early when the car has moved
        # beyond what the wall slots cover: the walls near it go into the slots, then on
        left = n
        while left > 0:
            done = sl.run_steps(sl.MJ_STEP, *self._addr, left, self._qpos, self._qvel,
                                self._ctrl, self._xfrc, self._sens, self.vehicle.f,
                                self.vehicle.ix, self._ramp, self._state, self._window)
            left -= done
            if left:
                self._refresh_slots()
        self._steps += n
        if any(w.number for w in self._instability):
            raise SimulationUnstableError(
                f"the physics became unstable before t={self._steps * self.model.opt.timestep:.3f}"
                " s (NaN or huge "
                "accelerations: MuJoCo reset the car, so the rest of the run would be void); "
                "a disturbance too violent for the car (a push's impulse or "
                "angular_impulse?) or car profile values out of range")

    def reset(self, pose: Pose2D) -> None:
        """Put the car at rest at ``pose`` (time, counters and servos reset; obstacles stay)."""
        mujoco.mj_resetData(self.model, self.data)
        self._reset_state()
        self._set_base_pose(pose.x, pose.y, 0.0, pose.theta)
        self._write_ctrl()
        self.obstacle_pool.restore()
        self._refresh_slots()
        mujoco.mj_forward(self.model, self.data)

    def _refresh_slots(self) -> None:
        slots = self.wall_slots
        if slots is not None:  # mj_resetData parked them; a teleport jumps
            q = self._free_q
            slots.refresh(float(self._qpos[q]), float(self._qpos[q + 1]))

    def _set_base_pose(self, x: float, y: float, z: float, yaw: float) -> None:
        q = self._free_q
        self._qpos[q:q + 3] = (x, y, z)
        self._qpos[q + 3:q + 7] = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))

    # -- truth ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def step_count(self) -> int:
        return self._steps

    @property
    def collision_count(self) -> int:
        """Number of collision episodes so far (see ``step``: one per contact episode)."""
        return int(self._state[sl.COUNT])

    def in_collision(self) -> bool:
        """True if the car touches anything but the floor (as of the last step)."""
        return bool(self._state[sl.HIT])

    def _yaw(self) -> float:
        # Python floats (tolist): the same IEEE arithmetic as on numpy scalars, ~5x cheaper
        w, x, y, z = self._qpos[self._free_q + 3:self._free_q + 7].tolist()
        return _yaw_of(w, x, y, z)

    def pose(self) -> Pose2D:
        """True pose of ``base_link`` in ``map``."""
        x, y, _, qw, qx, qy, qz = self._qpos[self._free_q:self._free_q + 7].tolist()
        return Pose2D(x, y, _yaw_of(qw, qx, qy, qz))

    def twist(self) -> Twist2D:
        """True planar twist of ``base_link`` in ``base_link``."""
        v = self._free_v
        vx_w, vy_w = self._qvel[v:v + 2].tolist()
        quat = self._qpos[self._free_q + 3:self._free_q + 7]
        yaw = _yaw_of(*quat.tolist())
        c, s = math.cos(yaw), math.sin(yaw)
        mujoco.mju_quat2Mat(self._mat, quat)
        # free-joint angular velocity is in the body frame; yaw rate is its world z part
        omega = float(self._mat[6:9] @ self._qvel[v + 3:v + 6])
        return Twist2D(c * vx_w + s * vy_w, -s * vx_w + c * vy_w, omega)

    @property
    def speed(self) -> float:
        """Forward speed of ``base_link`` (m/s, negative when reversing)."""
        v, yaw = self._free_v, self._yaw()
        vx, vy = self._qvel[v:v + 2].tolist()
        return math.cos(yaw) * vx + math.sin(yaw) * vy

    @property
    def steering_angle(self) -> float:
        """Bicycle-equivalent angle of the actual front wheels (mean of both inversions)."""
        car = self.config.car
        wheelbase, half_track = car.wheelbase, 0.5 * car.track_width
        tl = math.tan(self._qpos[self._steer_q[0]])
        tr = math.tan(self._qpos[self._steer_q[1]])
        kl = wheelbase * tl / (wheelbase + half_track * tl)
        kr = wheelbase * tr / (wheelbase - half_track * tr)
        return 0.5 * (math.atan(kl) + math.atan(kr))

    @property
    def wheel_angles(self) -> tuple[float, float]:
        """Actual (left, right) front wheel steering angles (rad)."""
        return float(self._qpos[self._steer_q[0]]), float(self._qpos[self._steer_q[1]])

    @property
    def setpoints(self) -> tuple[float, float]:
        """The ramped (speed, bicycle angle) set points the servos track now."""
        return float(self._ramp[sl.V_REF]), float(self._ramp[sl.D_REF])

    def laser_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and rotation (3, 3) of the ``lidar`` site, from the current
        ``qpos`` (exact even right after a teleport, unlike the last step's ``site_xpos``)."""
        q = self._free_q
        mujoco.mju_quat2Mat(self._mat, self._qpos[q + 3:q + 7])
        rot = self._mat.reshape(3, 3).copy()
        pos = self._qpos[q:q + 3] + rot @ self.model.site_pos[self.lidar_site]
        return pos, rot

    def laser_pose(self) -> Pose2D:
        """Planar pose of the ``laser`` frame in ``map``."""
        pos, rot = self.laser_frame()
        return Pose2D(float(pos[0]), float(pos[1]), math.atan2(rot[1, 0], rot[0, 0]))

    # -- geometry queries ----------------------------------------------------------------
    @property
    def culls_walls(self) -> bool:
        """True when the physics collides only with the walls near the car (big maps)."""
        return self.wall_slots is not None

    @property
    def wall_scene(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The model and data holding every static wall: ``(model, data)`` of the world, or
        of the separate wall model when walls are culled (``wall_geom_ids`` index it)."""
        if self._wall_model is None:
            return self.model, self.data
        return self._wall_model.model, self._wall_model.data

    @property
    def wall_geom_ids(self) -> np.ndarray:
        """Ids of the track's static wall geoms (group 0, world body, not the floor) in
        ``wall_scene``."""
        return self._walls.copy()

    def static_walls(self) -> list[Obstacle]:
        """The track's static box/cylinder geoms (group 0, in the world body) seen from above."""
        m, d = self.wall_scene
        out = []
        for g in self._walls:
            gtype = int(m.geom_type[g])
            if gtype not in (int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_CYLINDER)):
                continue
            mat = d.geom_xmat[g]
            pose = Pose2D(float(d.geom_xpos[g][0]), float(d.geom_xpos[g][1]),
                          math.atan2(mat[3], mat[0]))
            size = m.geom_size[g]
            if gtype == int(mujoco.mjtGeom.mjGEOM_BOX):
                out.append(Obstacle(m.geom(g).name, "box", pose, (float(size[0]), float(size[1]))))
            else:
                out.append(Obstacle(m.geom(g).name, "cylinder", pose,
                                    (float(size[0]), float(size[0]))))
        return out

    def clearance(self) -> float:
        """Minimum distance (m) from the car's chassis to any wall or obstacle (negative when
        penetrating), capped at ``config.clearance_cutoff``.

        Geoms are visited nearest-first by a cheap lower bound (centre distance minus both
        bounding radii), and ``mj_geomDistance`` runs only while a geom could still be nearer.
        """
        m, d, c = self.model, self.data, self.chassis_geom
        ids = self._walls
        extra = np.asarray(self.obstacle_pool.geom_ids, dtype=np.int64)
        best = self.config.clearance_cutoff
        if self._wall_model is not None:  # walls in their model, obstacles in this one
            walls = self._wall_model
            walls.place_proxy(d.geom_xpos[c], d.geom_xmat[c])
            if self._wall_xy_rb is None:  # the walls never move there: gather them once
                self._wall_xy_rb = (walls.data.geom_xpos[ids, :2].copy(),
                                    walls.model.geom_rbound[ids].copy())
            best = _nearest(walls.model, walls.data, walls.proxy, ids, best, self._wall_xy_rb)
            return _nearest(m, d, c, extra, best)
        if extra.size:
            ids = np.concatenate((ids, extra))
        return _nearest(m, d, c, ids, best)

    # -- disturbances --------------------------------------------------------------------
    def teleport(self, dx: float, dy: float, dtheta: float) -> None:
        """Move the car by (dx, dy) in ``map`` and rotate it by dtheta about ``base_link``.

        With ``keep_velocity_on_teleport`` the body-frame velocity is kept (the world-frame
        linear velocity turns with the car); otherwise the car stops dead.
        """
        q, v = self._free_q, self._free_v
        x, y, z = self._qpos[q:q + 3]
        yaw = self._yaw()
        self._set_base_pose(x + dx, y + dy, z, wrap_angle(yaw + dtheta))
        if self.config.keep_velocity_on_teleport:
            c, s = math.cos(dtheta), math.sin(dtheta)
            vx, vy = self._qvel[v], self._qvel[v + 1]
            self._qvel[v:v + 2] = (c * vx - s * vy, s * vx + c * vy)
        else:
            self._qvel[:] = 0.0
            self.vehicle.stop_wheels()
        self._refresh_slots()
        mujoco.mj_forward(self.model, self.data)

    def push(self, impulse_xy: tuple[float, float], angular_impulse: float = 0.0) -> None:
        """Apply an instantaneous impulse (N s) at the car's centre of mass and an angular
        impulse (N m s) about the vertical: ``qvel += M^-1 J^T p``."""
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        mujoco.mj_jacSubtreeCom(m, d, jacp, self.base_body)
        mujoco.mj_jacBody(m, d, None, jacr, self.base_body)
        gen = (jacp.T @ np.array([impulse_xy[0], impulse_xy[1], 0.0])
               + jacr.T @ np.array([0.0, 0.0, angular_impulse]))
        dq = np.zeros((1, m.nv))
        mujoco.mj_solveM(m, d, dq, gen.reshape(1, -1))
        d.qvel[:] += dq[0]
        mujoco.mj_forward(m, d)

    def spawn_obstacle(
        self, name: str, shape: str, pose: Pose2D, half_extents: tuple[float, float]
    ) -> Obstacle:
        """Place a box (half extents x, y) or cylinder (radius = half_extents[0]) at ``pose``;
        it collides and shows in the lidar from the next step/scan."""
        obstacle = self.obstacle_pool.spawn(name, shape, pose, half_extents)
        mujoco.mj_forward(self.model, self.data)
        return obstacle

    def move_obstacle(self, name: str, pose: Pose2D) -> Obstacle:
        obstacle = self.obstacle_pool.move(name, pose)
        mujoco.mj_forward(self.model, self.data)
        return obstacle

    def remove_obstacle(self, name: str) -> None:
        self.obstacle_pool.remove(name)
        mujoco.mj_forward(self.model, self.data)

    def obstacles(self) -> list[Obstacle]:
        """The run-time obstacles in use."""
        return self.obstacle_pool.obstacles()


_CULL_MARGIN = 0.5  # m the car may move between wall-slot refreshes (sim/wall_culling.py)


def _yaw_of(w: float, x: float, y: float, z: float) -> float:
    """Heading (rad) of the unit quaternion (w, x, y, z) about the world z axis."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _nearest(m: mujoco.MjModel, d: mujoco.MjData, c: int, ids: np.ndarray,
             best: float, xy_rb: tuple[np.ndarray, np.ndarray] | None = None) -> float:
    """min(best, distance from geom ``c`` to the nearest of ``ids``), nearest-first.
    ``xy_rb``: the geoms' planar positions and bounding radii, when they are static."""
    if ids.size == 0:
        return float(best)
    centre = d.geom_xpos[c]
    xy, rb = xy_rb if xy_rb is not None else (d.geom_xpos[ids, :2], m.geom_rbound[ids])
    lower = np.linalg.norm(xy - centre[:2], axis=1) - rb - m.geom_rbound[c]
    near = np.flatnonzero(lower < best)  # the others cannot be nearer (sorting all of a
    for i in near[np.argsort(lower[near])]:  # big map's walls cost more than the distances)
        if lower[i] >= best:
            break
        best = min(best, mujoco.mj_geomDistance(m, d, c, int(ids[i]), best, None))
    return float(best)
