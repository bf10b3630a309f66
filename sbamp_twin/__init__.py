"""sbamp-twin: a MuJoCo digital twin of an F1/10 car running SBAMP.

The flat public API: typed messages, the car's parameters, every module's config, scenario
loading and building, and (loaded on first use, since they pull in MuJoCo and numba) the
runner, the Stack, the World and the centerline::

    import sbamp_twin as st
    sc = st.load_scenario("scenarios/straightaway.yaml").with_overrides(duration_s=10.0)
    result = st.run_scenario(sc, out_dir=None)
    print(result.metrics["collisions"])
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from sbamp_twin.controllers.config import (
    AckermannConfig,
    DemoConfig,
    LidarSpec,
    PurePursuitConfig,
    SafetyConfig,
    SbampConfig,
)
from sbamp_twin.errors import (
    HardwareUnavailableError,
    MapImportError,
    SbampError,
    ScenarioError,
    TrackError,
    UserInputError,
)
from sbamp_twin.hardware.config import HardwareConfig
from sbamp_twin.messages import (
    Arm,
    ControllerState,
    DriveCommand,
    Obstacle,
    OccupancyGrid,
    Odometry,
    Path,
    PlanResult,
    Pose2D,
    Scan,
    Twist2D,
    Waypoint,
)
from sbamp_twin.metrics_report import RunMetricsReport, metrics_schema
from sbamp_twin.params import F1TENTH, CarParams
from sbamp_twin.planning.config import GridConfig, RRTStarConfig, WaypointConfig
from sbamp_twin.runtime.config import StackConfig
from sbamp_twin.scenario import Scenario, load_scenario, scenario_schema
from sbamp_twin.sensors.config import LidarConfig, OdometryConfig
from sbamp_twin.sim.config import WorldConfig

if TYPE_CHECKING:
    from sbamp_twin.centerline import Centerline
    from sbamp_twin.runtime.sim_runner import RunResult, SimRun, run_scenario
    from sbamp_twin.runtime.stack import Stack
    from sbamp_twin.sim.world import World

__version__ = "0.1.0"

# Lazy (PEP 562): these modules import MuJoCo or compile numba kernels, so loading a
# scenario (or printing --help) does not pay for them until a script uses one.
_LAZY = {
    "run_scenario": "sbamp_twin.runtime.sim_runner",
    "RunResult": "sbamp_twin.runtime.sim_runner",
    "SimRun": "sbamp_twin.runtime.sim_runner",
    "Stack": "sbamp_twin.runtime.stack",
    "World": "sbamp_twin.sim.world",
    "Centerline": "sbamp_twin.centerline",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sbamp_twin' has no attribute {name!r}")


__all__ = [
    "F1TENTH",
    "AckermannConfig",
    "Arm",
    "CarParams",
    "Centerline",
    "ControllerState",
    "DemoConfig",
    "DriveCommand",
    "GridConfig",
    "HardwareConfig",
    "HardwareUnavailableError",
    "LidarConfig",
    "LidarSpec",
    "MapImportError",
    "Obstacle",
    "OccupancyGrid",
    "Odometry",
    "OdometryConfig",
    "Path",
    "PlanResult",
    "Pose2D",
    "PurePursuitConfig",
    "RRTStarConfig",
    "RunMetricsReport",
    "RunResult",
    "SafetyConfig",
    "SbampConfig",
    "SbampError",
    "Scan",
    "Scenario",
    "ScenarioError",
    "SimRun",
    "Stack",
    "StackConfig",
    "TrackError",
    "Twist2D",
    "UserInputError",
    "Waypoint",
    "WaypointConfig",
    "World",
    "WorldConfig",
    "load_scenario",
    "metrics_schema",
    "run_scenario",
    "scenario_schema",
]
