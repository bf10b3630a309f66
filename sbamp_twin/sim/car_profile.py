"""Car profiles: the tyre, drivetrain, steering and mass parameters of the simulated car.

A profile is a YAML file beside the MJCF car (``models/cars/<name>.yaml``, found through
the same models directory as ``models/roboracer.xml``) or a user's own file. Each number
says where it comes from in ``sources``. It is the one place a car's numbers are written:
the world builds the MJCF car from it (``sim/vehicle.apply_profile``: wheels, chassis box
and lidar placed from ``chassis``, masses from ``mass``/``yaw_inertia``/
``front_axle_load``) and the stack's ``CarParams`` is derived from it (``car_params``:
geometry, steering and speed limits, the g-g limits), so physics, planner, controllers
and safety layer see the same car. What a profile leaves unstated in ``chassis``,
``steering`` and the drivetrain's speed limits is the project's F1/10 chassis with
f1tenth_gym's limits (``CarParams``' defaults).

Tyre curves (per axle, per unit normal load, scaled by ``mu``):
- ``pacejka``: F / F_z = D sin(C atan(B s - E (B s - atan(B s)))), s = slip angle (rad)
  or slip ratio;
- ``linear``: F / F_z = B s, saturating at 1 (f1tenth_gym's cornering stiffness C_S = B).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from sbamp_twin.config_model import plain
from sbamp_twin.errors import UserInputError, yaml_problem
from sbamp_twin.params import F1TENTH, CarParams
from sbamp_twin.sim.model_files import models_dir

MODELS_DIR = models_dir()  # $SBAMP_TWIN_MODELS, the package's data or the checkout's
CARS_DIR = MODELS_DIR / "cars"
DEFAULT_PROFILE = "forzaeth_nuc2"
GRAVITY = 9.81


class ProfileError(UserInputError):
    """A car profile that cannot be found or does not validate."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


class TyreCurve(_Strict):
    """One tyre curve (lateral for an axle, or longitudinal for all four wheels)."""

    model: Literal["pacejka", "linear"] = "pacejka"
    B: float = Field(gt=0.0)  # stiffness factor (linear: slope per unit load, 1/rad)
    C: float = Field(1.0, gt=0.0)  # shape factor
    D: float = Field(1.0, gt=0.0, le=3.0)  # peak factor: peak force / (mu F_z)
    E: float = Field(0.0, le=1.0)  # curvature factor

    def force(self, slip: np.ndarray | float, load: np.ndarray | float,
              mu: float = 1.0) -> np.ndarray:
        """Force (N) at ``slip`` under normal ``load`` (N), numpy (for fits and references)."""
        s = np.asarray(slip, dtype=float)
        if self.model == "linear":
            return mu * np.asarray(load) * np.clip(self.B * s, -1.0, 1.0)
        bs = self.B * s
        return (mu * np.asarray(load) * self.D
                * np.sin(self.C * np.arctan(bs - self.E * (bs - np.arctan(bs)))))

    def as_array(self) -> np.ndarray:
        """(kind, B, C, D, E) for the compiled tyre kernel (kind 0 pacejka, 1 linear)."""
        kind = 0.0 if self.model == "pacejka" else 1.0
        return np.array([kind, self.B, self.C, self.D, self.E])


class Tyres(_Strict):
    front: TyreCurve
    rear: TyreCurve
    longitudinal: TyreCurve


class Chassis(_Strict):
    """Where the wheels, the footprint and the lidar sit (m; base_link is the centre of the
    rear axle on the ground). Defaults: the project's F1/10 Traxxas chassis."""

    wheelbase: float = Field(F1TENTH.wheelbase, ge=0.1, le=2.0)
    track_width: float = Field(F1TENTH.track_width, ge=0.05, le=2.0)  # wheel centre to centre
    wheel_radius: float = Field(F1TENTH.wheel_radius, ge=0.01, le=0.5)
    length: float = Field(F1TENTH.length, ge=0.1, le=5.0)  # footprint (collision box)
    width: float = Field(F1TENTH.width, ge=0.05, le=2.0)
    footprint_x: float = Field(F1TENTH.footprint_x, ge=-2.0, le=2.0)  # its centre, ahead
    lidar_x: float = Field(F1TENTH.lidar_x, ge=-2.0, le=2.0)  # ahead of base_link
    lidar_z: float = Field(F1TENTH.lidar_z, ge=0.0, le=2.0)  # above the ground

    @model_validator(mode="after")
    def _fits(self) -> Chassis:
        half = 0.5 * self.length
        if not (self.footprint_x - half <= 0.0 and self.wheelbase <= self.footprint_x + half):
            raise ValueError("both axles must lie inside the footprint "
                             "(footprint_x -+ length / 2 around 0 and wheelbase)")
        if self.track_width + 2.0 * 0.0225 > self.width + 0.1:
            raise ValueError("track_width: the wheels stick out more than 5 cm beyond the "
                             "footprint's width")
        return self


class Steering(_Strict):
    time_constant: float = Field(0.0, ge=0.0, le=2.0)  # s, first-order servo (0: none)
    max_angle: float = Field(F1TENTH.max_steer, gt=0.0, le=0.8)  # rad, bicycle angle
    max_rate: float = Field(F1TENTH.max_steer_rate, gt=0.0, le=100.0)  # rad/s, servo slew


class Drivetrain(_Strict):
    """4WD: a viscous centre coupling, open front and rear differentials, and a VESC-style
    speed loop on motor torque."""

    max_accel: float = Field(gt=0.0, le=30.0)  # m/s^2 the motor torque can give the car
    max_decel: float = Field(gt=0.0, le=30.0)  # m/s^2 of (regenerative) braking
    speed_time_constant: float = Field(0.05, gt=0.0, le=2.0)  # s, speed loop on the car
    wheel_inertia: float = Field(1.0e-4, gt=0.0, le=1.0)  # kg m^2 per wheel (spin)
    # N m s/rad: viscous centre coupling between the front and rear differentials
    center_coupling: float = Field(0.01, ge=0.0, le=10.0)
    max_speed: float = Field(F1TENTH.max_speed, gt=0.0, le=100.0)  # m/s forward
    min_speed: float = Field(F1TENTH.min_speed, ge=-100.0, le=0.0)  # m/s, reverse (< 0)


class CarProfile(_Strict):
    """Everything that makes the simulated car drive like a particular real one."""

    name: str
    mass: float = Field(gt=0.5, le=50.0)  # kg, whole car
    yaw_inertia: float = Field(gt=0.0, le=5.0)  # kg m^2 about the CG
    front_axle_load: float = Field(gt=0.05, lt=0.95)  # static share of weight on the front
    mu: float = Field(1.0, gt=0.0, le=3.0)  # friction scale of every tyre curve
    tyres: Tyres
    chassis: Chassis = Chassis()
    steering: Steering = Steering()
    drivetrain: Drivetrain
    sources: dict[str, str] = {}
    description: str = ""

    @model_validator(mode="after")
    def _sources_name_fields(self) -> CarProfile:
        for key in self.sources:
            obj: object = self
            for part in key.split("."):
                if not hasattr(obj, part):
                    raise ValueError(f"sources: {key!r} names no profile field")
                obj = getattr(obj, part)
        return self

    @model_validator(mode="after")
    def _inner_wheel_can_turn(self) -> CarProfile:
        if self.inner_wheel_angle() > 1.2:
            raise ValueError("steering.max_angle: the inner front wheel would turn past "
                             "1.2 rad on this chassis (wheelbase, track_width)")
        return self

    def inner_wheel_angle(self) -> float:
        """rad, the inner front wheel's angle at full steering (Ackermann geometry)."""
        c, t = self.chassis, math.tan(self.steering.max_angle)
        gap = c.wheelbase - 0.5 * c.track_width * t
        return math.atan2(c.wheelbase * t, gap) if gap > 0.0 else math.pi / 2

    @property
    def lr(self) -> float:
        """CG to rear axle (m): the static load share on the front times the wheelbase."""
        return self.front_axle_load * self.chassis.wheelbase

    def car_params(self) -> CarParams:
        """The car every layer of the stack reads: this profile's geometry, mass, CG,
        steering and speed limits, and g-g limits (drive, brake, peak lateral)."""
        c, drive = self.chassis, self.drivetrain
        return CarParams(
            mass=self.mass, yaw_inertia=self.yaw_inertia, wheelbase=c.wheelbase, lr=self.lr,
            length=c.length, width=c.width, footprint_x=c.footprint_x,
            wheel_radius=c.wheel_radius, track_width=c.track_width,
            max_steer=self.steering.max_angle, max_steer_rate=self.steering.max_rate,
            max_accel=drive.max_accel, max_decel=drive.max_decel,
            max_lateral_accel=self.peak_lateral_accel(), max_speed=drive.max_speed,
            min_speed=drive.min_speed, lidar_x=c.lidar_x, lidar_z=c.lidar_z)

    def peak_lateral_accel(self) -> float:
        """m/s^2: both axles at their peak lateral force under the static loads."""
        def peak(curve: TyreCurve) -> float:
            return curve.D if curve.model == "pacejka" else 1.0

        share = self.front_axle_load
        return self.mu * GRAVITY * (share * peak(self.tyres.front)
                                    + (1.0 - share) * peak(self.tyres.rear))

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)


def profile_path(value: str, base_dir: str | Path | None) -> str:
    """A profile as named in a file: a YAML path relative to that file's ``base_dir``, or a
    built-in name (unchanged)."""
    path = Path(value).expanduser()
    if base_dir is not None and not path.is_absolute() and path.suffix.lower() in (
            ".yaml", ".yml"):
        return str(Path(base_dir) / path)
    return value


def with_profile_car(data: Any, base_dir: str | Path | None = None) -> Any:
    """A scenario's raw input with its ``car`` section derived from its car profile
    (``world.profile``, default ``DEFAULT_PROFILE``): the profile is the one place the car's
    numbers are written. A ``car`` value stated in the file must equal the profile's
    (ValueError naming both otherwise); a profile that does not load is left to the world
    section's validation, which names it."""
    data = plain(data)
    if not isinstance(data, dict):
        return data
    world = data.get("world")
    name = world.get("profile", DEFAULT_PROFILE) if isinstance(world, dict) else DEFAULT_PROFILE
    if not isinstance(name, str) or not name:
        return data
    try:
        profile = load_profile(profile_path(name, base_dir))
    except (ProfileError, OSError, ValueError):
        return data
    derived = profile.car_params().model_dump()
    stated = data.get("car")
    if stated is None:
        stated = {}
    if not isinstance(stated, dict):
        return data  # validation names the field
    for key, value in stated.items():
        if key in derived and isinstance(value, int | float) and not isinstance(value, bool) \
                and value != derived[key]:
            raise ValueError(
                f"field 'car.{key}' ({value:g}) disagrees with car profile {profile.name!r} "
                f"({derived[key]:g}): the car's numbers come from its profile "
                "(world.profile); write them in a profile file (docs/vehicle.md)")
    return {**data, "car": {**derived, **stated}}


def builtin_profiles() -> list[str]:
    return sorted(p.stem for p in CARS_DIR.glob("*.yaml"))


def load_profile(name_or_path: str | Path) -> CarProfile:
    """A built-in profile by name (``models/cars/<name>.yaml``) or a YAML file by path."""
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith((".yaml", ".yml")) or path.is_file()):
        path = CARS_DIR / f"{text}.yaml"
        if not path.is_file():
            raise ProfileError(f"car profile {text!r}: no such built-in profile "
                               f"(built-in: {', '.join(builtin_profiles())}) and no such file")
    if not path.is_file():
        raise ProfileError(f"car profile {text!r}: file not found")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ProfileError(f"{path}: not valid YAML: {yaml_problem(exc)}") from None
    if not isinstance(raw, dict):
        raise ProfileError(f"{path}: a car profile is a mapping of fields")
    try:
        return CarProfile.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "profile"
        msg = str(err["msg"]).removeprefix("Value error, ")
        raise ProfileError(f"{path}: field '{where}': {msg}") from None


def check_chassis(profile: CarProfile, wheel_mass: float, knuckle_mass: float) -> None:
    """The profile's mass must exceed the unsprung parts the MJCF car carries."""
    if profile.mass <= 4.0 * wheel_mass + 2.0 * knuckle_mass + 0.1:
        raise ProfileError(f"car profile {profile.name!r}: field 'mass': {profile.mass} kg is "
                           "less than the wheels and knuckles of the car model")

