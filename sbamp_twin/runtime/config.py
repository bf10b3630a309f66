"""The stack's configuration: every module's config dataclass, in one place.

``stack_config_from_scenario`` merges a scenario's per-module sections into the module
defaults (checked names and types, errors that name the field). The sim runner, the
hardware node and log replay all build their stack from this one function.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from sbamp_twin.controllers.ackermann import AckermannConfig
from sbamp_twin.controllers.pure_pursuit import PurePursuitConfig
from sbamp_twin.controllers.safety import SafetyConfig
from sbamp_twin.controllers.sbamp import SbampConfig
from sbamp_twin.params import F1TENTH, CarParams
from sbamp_twin.planning.next_waypoint import WaypointConfig
from sbamp_twin.planning.occupancy_grid import GridConfig
from sbamp_twin.planning.rrt_star import RRTStarConfig


@dataclass(frozen=True)
class StackConfig:
    """The stack's defaults, tuned for the car; scenarios override them section by section."""

    arm: str = "sbamp"
    nominal_speed: float = 1.0
    control_hz: float = 60.0
    planner_period_s: float = 0.25
    car: CarParams = F1TENTH
    # A 0.15 m margin keeps planned paths far enough from obstacles that the controller's
    # clearance-based slow-down (ackermann) does not stall the car.
    grid: GridConfig = field(default_factory=lambda: GridConfig(inflation_margin=0.15))
    waypoint: WaypointConfig = field(default_factory=WaypointConfig)
    planner: RRTStarConfig = field(default_factory=RRTStarConfig)
    controller: SbampConfig = field(default_factory=SbampConfig)
    pure_pursuit: PurePursuitConfig = field(default_factory=PurePursuitConfig)
    # Slow down within 0.25 m of an obstacle, so passing an object on a planned path keeps
    # its pace, and stop 0.08 m short: beyond the distance at which emergency braking
    # (iTTC 0.4 s) fires at creeping speed, so a multi-point turn in a 2 m corridor is the
    # controller's own work, not a series of AEB stops.
    ackermann: AckermannConfig = field(
        default_factory=lambda: AckermannConfig(slow_clearance_m=0.25, stop_clearance_m=0.08))
    safety: SafetyConfig = field(default_factory=SafetyConfig)


SECTIONS = ("grid", "waypoint", "planner", "controller", "pure_pursuit", "ackermann", "safety")


def _with_speed(cfg: object, speed: float) -> object:
    """Set ``nominal_speed`` on a module config that has one (unless overridden)."""
    names = {f.name for f in dataclasses.fields(cfg)}  # type: ignore[arg-type]
    return dataclasses.replace(cfg, nominal_speed=speed) if "nominal_speed" in names else cfg  # type: ignore[type-var]


def stack_config_from_scenario(scenario: object) -> StackConfig:
    from sbamp_twin.errors import ScenarioError, UserInputError
    from sbamp_twin.scenario import Scenario, apply_overrides

    assert isinstance(scenario, Scenario)
    src = scenario.source or "<scenario>"
    speed = scenario.nominal_speed
    defaults = StackConfig()
    sections = {name: _with_speed(getattr(defaults, name), speed) for name in SECTIONS}
    built = {
        name: apply_overrides(default, getattr(scenario, name), name, src)
        for name, default in sections.items()
    }
    # One control rate for everything, and SBAMP maps its field with the ackermann section.
    rate = scenario.rates.control_hz
    try:
        built["controller"] = dataclasses.replace(
            built["controller"], control_rate_hz=rate, ackermann=built["ackermann"])
        built["pure_pursuit"] = dataclasses.replace(built["pure_pursuit"], control_rate_hz=rate)
    except (ValueError, UserInputError) as exc:  # a config's __post_init__ refused it
        raise ScenarioError(f"{src}: {exc}") from None
    return StackConfig(
        arm=scenario.arm,
        nominal_speed=speed,
        control_hz=scenario.rates.control_hz,
        planner_period_s=scenario.rates.planner_period_s,
        **built,
    )
