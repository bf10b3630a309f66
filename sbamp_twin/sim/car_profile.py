"""Car profiles: the tyre, drivetrain, steering and mass parameters of the simulated car.

A profile is a YAML file beside the MJCF car (``models/cars/<name>.yaml``, found through
the same models directory as ``models/roboracer.xml``) or a user's own file. Each number
says where it comes from in ``sources``. The chassis geometry (wheelbase, track, wheel
radius, lidar) stays in the MJCF and ``CarParams``; a profile says how the mass sits on it
(``front_axle_load``) and how the tyres and drivetrain behave.

Tyre curves (per axle, per unit normal load, scaled by ``mu``):
- ``pacejka``: F / F_z = D sin(C atan(B s - E (B s - atan(B s)))), s = slip angle (rad)
  or slip ratio;
- ``linear``: F / F_z = B s, saturating at 1 (f1tenth_gym's cornering stiffness C_S = B).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from sbamp_twin.errors import UserInputError
from sbamp_twin.params import CarParams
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


class Steering(_Strict):
    time_constant: float = Field(0.0, ge=0.0, le=2.0)  # s, first-order servo (0: none)


class Drivetrain(_Strict):
    """4WD: a viscous centre coupling, open front and rear differentials, and a VESC-style
    speed loop on motor torque."""

    max_accel: float = Field(gt=0.0, le=30.0)  # m/s^2 the motor torque can give the car
    max_decel: float = Field(gt=0.0, le=30.0)  # m/s^2 of (regenerative) braking
    speed_time_constant: float = Field(0.05, gt=0.0, le=2.0)  # s, speed loop on the car
    wheel_inertia: float = Field(1.0e-4, gt=0.0, le=1.0)  # kg m^2 per wheel (spin)
    # N m s/rad: viscous centre coupling between the front and rear differentials
    center_coupling: float = Field(0.01, ge=0.0, le=10.0)


class CarProfile(_Strict):
    """Everything that makes the simulated car drive like a particular real one."""

    name: str
    mass: float = Field(gt=0.5, le=50.0)  # kg, whole car
    yaw_inertia: float = Field(gt=0.0, le=5.0)  # kg m^2 about the CG
    front_axle_load: float = Field(gt=0.05, lt=0.95)  # static share of weight on the front
    mu: float = Field(1.0, gt=0.0, le=3.0)  # friction scale of every tyre curve
    tyres: Tyres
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

    def lr(self, wheelbase: float) -> float:
        """CG to rear axle (m) on a chassis of ``wheelbase``."""
        return self.front_axle_load * wheelbase

    def car_params(self, base: CarParams) -> CarParams:
        """``base`` (the chassis geometry) with this profile's mass, inertia, CG and limits."""
        lr = self.lr(base.wheelbase)
        return base.replace(mass=self.mass, yaw_inertia=self.yaw_inertia,
                            lr=lr, lf=base.wheelbase - lr, max_accel=self.drivetrain.max_accel,
                            max_decel=self.drivetrain.max_decel,
                            max_lateral_accel=self.peak_lateral_accel())

    def peak_lateral_accel(self) -> float:
        """m/s^2: both axles at their peak lateral force under the static loads."""
        def peak(curve: TyreCurve) -> float:
            return curve.D if curve.model == "pacejka" else 1.0

        share = self.front_axle_load
        return self.mu * GRAVITY * (share * peak(self.tyres.front)
                                    + (1.0 - share) * peak(self.tyres.rear))

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)


def profile_limits(car: CarParams, profile: CarProfile) -> CarParams:
    """``car`` with the profile's g-g limits (drive, brake, lateral), geometry untouched:
    how the stack, which never loads profiles, gets the car's limits as plain numbers."""
    full = profile.car_params(car)
    return car.replace(max_accel=full.max_accel, max_decel=full.max_decel,
                       max_lateral_accel=full.max_lateral_accel)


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
        raise ProfileError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise ProfileError(f"{path}: a car profile is a mapping of fields")
    try:
        return CarProfile.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "profile"
        raise ProfileError(f"{path}: field '{where}': {err['msg']}") from None


def check_chassis(profile: CarProfile, wheel_mass: float, knuckle_mass: float) -> None:
    """The profile's mass must exceed the unsprung parts the MJCF car carries."""
    if profile.mass <= 4.0 * wheel_mass + 2.0 * knuckle_mass + 0.1:
        raise ProfileError(f"car profile {profile.name!r}: field 'mass': {profile.mass} kg is "
                           "less than the wheels and knuckles of the car model")

