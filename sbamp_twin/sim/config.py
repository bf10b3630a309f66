"""The typed config of the simulated world, loadable without MuJoCo."""

from __future__ import annotations

from pydantic import Field, ValidationInfo, field_validator

from sbamp_twin.config_model import ConfigModel, FilePath
from sbamp_twin.params import CarParams
from sbamp_twin.sim.car_profile import DEFAULT_PROFILE, ProfileError, load_profile, profile_path


class WorldConfig(ConfigModel):
    """How the world is built and how the car's actuators behave."""

    physics_dt: float = Field(0.001, gt=0.0, le=0.01)
    """s, physics step (1 kHz; the scenario's ``rates.physics_dt``)."""
    max_accel: float | None = Field(None, gt=0.0, le=100.0)
    """m/s^2, ramp of the wheel-speed set point; None: ``car.max_accel`` speeding up and
    ``car.max_decel`` slowing down."""
    max_steer_rate: float | None = Field(None, gt=0.0, le=100.0)
    """rad/s, ramp of the bicycle angle; None: ``car.max_steer_rate``."""
    obstacle_slots: int = Field(8, ge=0, le=1000)
    """Pre-allocated run-time obstacles."""
    max_obstacle_half_extent: float = Field(2.0, gt=0.0, le=100.0)
    """m, largest box half side / cylinder radius."""
    obstacle_height: float = Field(0.5, gt=0.0, le=100.0)
    """m, tall enough for the lidar (0.12 m) to see."""
    keep_velocity_on_teleport: bool = True
    """Keep the body-frame velocity across a teleport."""
    clearance_cutoff: float = Field(10.0, gt=0.0, le=1000.0)
    """m; clearance() never reports more than this."""
    collision_release_s: float = Field(0.2, ge=0.0, le=60.0)
    """s without contact that ends a collision episode: a car pressed against a wall
    chatters in and out of contact, and that must count as one collision, not dozens."""
    car: CarParams = CarParams()
    """Geometry and limits the world clamps commands to and checks the MJCF car against.
    Unstated, ``World`` takes the car profile's (``profile``); a scenario derives it from
    the profile too (its ``car`` section)."""
    car_xml: FilePath | None = None
    """The MJCF car (its numbers must match ``car``); None: the packaged roboracer.xml. In
    a scenario file, relative to the file."""
    profile: str = Field(DEFAULT_PROFILE, min_length=1)
    """Car profile (tyres, drivetrain, steering, mass): a built-in name (models/cars/) or a
    YAML file of one's own, e.g. written by ``sbamp-twin calibrate``."""
    cull_walls_above: int = Field(64, ge=0)
    """A track with more static box walls than this (an imported map) collides only with
    the walls near the car, kept in ``wall_slots`` slots (sim/wall_culling.py); lidar and
    clearance still see every wall. The project's own tracks stay below it."""
    wall_slots: int = Field(32, ge=1, le=1000)
    """Mocap boxes holding the walls near the car when walls are culled."""

    @field_validator("profile")
    @classmethod
    def _profile_file_relative_to_scenario(cls, value: str, info: ValidationInfo) -> str:
        """A profile YAML named in a scenario file is relative to that file; a profile that
        does not load fails where the config is read."""
        value = profile_path(value, (info.context or {}).get("base_dir"))
        try:
            load_profile(value)
        except ProfileError as exc:
            raise ValueError(str(exc)) from None
        return value
