"""The stack's configuration: one typed tree of every module's config.

``StackConfig`` is what the Stack is built from (in sim, on the car and in log replay);
``Scenario.stack_config()`` makes it from a scenario file. The tuned defaults are the
module configs' own defaults: there is one default per value. Values several modules
read are stated once and derived everywhere else (``STACK_SHARED``): the nominal speed
(SBAMP, its demonstrations, the Ackermann limiter, pure pursuit), the control rate
(SBAMP, pure pursuit), the car's half width (grid inflation, waypoint offsets) and lidar
position (AEB); SBAMP maps its field with the ``ackermann`` section.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field, model_validator

from sbamp_twin.config_model import ConfigModel, Mirror, Shared, unify
from sbamp_twin.controllers.config import (
    AckermannConfig,
    PurePursuitConfig,
    SafetyConfig,
    SbampConfig,
)
from sbamp_twin.messages import Arm
from sbamp_twin.params import CarParams
from sbamp_twin.planning.config import (
    GridConfig,
    RRTStarConfig,
    SpeedProfileConfig,
    WaypointConfig,
)


def shared_values(control_rate: str) -> tuple[Shared, ...]:
    """The stack's shared values; ``control_rate`` is where the tree states the rate."""
    return (
        Shared("the nominal speed", (
            ("nominal_speed", 1.0), ("controller.nominal_speed", 1.0),
            ("controller.demos.nominal_speed", 1.0), ("ackermann.nominal_speed", 1.0),
            ("pure_pursuit.nominal_speed", 1.0))),
        Shared("the control rate", (
            (control_rate, 1.0), ("controller.control_rate_hz", 1.0),
            ("pure_pursuit.control_rate_hz", 1.0))),
        Shared("the car's width", (
            ("car.width", 1.0), ("grid.car_half_width", 0.5), ("waypoint.car_half_width", 0.5))),
        Shared("the lidar's position", (("car.lidar_x", 1.0), ("safety.lidar_x", 1.0))),
        Shared("the demonstrations' gain", (
            ("controller.demo_gain", 1.0), ("controller.demos.gain", 1.0))),
    )


STACK_SHARED = shared_values("control_hz")
STACK_MIRRORS = (Mirror("controller.ackermann", "ackermann", AckermannConfig),)


class StackConfig(ConfigModel):
    """Everything the Stack is built from; shared values agree by construction."""

    arm: Arm = "sbamp"
    nominal_speed: float = Field(1.0, gt=0.0, le=20.0)
    """m/s, cruise speed of every controller."""
    control_hz: float = Field(60.0, ge=10.0, le=1000.0)
    """Hz, the control loop's rate."""
    planner_period_s: float = Field(0.25, gt=0.0, le=5.0)
    """s between planning cycles (dt_G)."""
    car: CarParams = CarParams()
    grid: GridConfig = GridConfig()
    waypoint: WaypointConfig = WaypointConfig()
    planner: RRTStarConfig = RRTStarConfig()
    controller: SbampConfig = SbampConfig()
    pure_pursuit: PurePursuitConfig = PurePursuitConfig()
    ackermann: AckermannConfig = AckermannConfig()
    safety: SafetyConfig = SafetyConfig()
    speed_profile: SpeedProfileConfig = SpeedProfileConfig()
    """How much of the car's g-g limits the plans' speed profile uses (both arms)."""

    shared_values = STACK_SHARED
    mirrored_sections = STACK_MIRRORS

    @model_validator(mode="before")
    @classmethod
    def _derive_shared(cls, data: Any) -> Any:
        return unify(data, cls.shared_values, cls.mirrored_sections)
