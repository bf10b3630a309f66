"""sbamp-twin: a MuJoCo digital twin of an F1/10 car running SBAMP.

The flat public API: typed messages, the car's parameters, centerlines, scenarios, and
(imported on first use, since they pull in MuJoCo or numba) the Stack and the runner::

    from sbamp_twin import load_scenario, run_scenario
    result = run_scenario(load_scenario("scenarios/straightaway.yaml"), out_dir=None)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from sbamp_twin.centerline import Centerline
from sbamp_twin.errors import (
    HardwareUnavailableError,
    MapImportError,
    SbampError,
    ScenarioError,
    TrackError,
    UserInputError,
)
from sbamp_twin.messages import (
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
from sbamp_twin.params import F1TENTH, CarParams
from sbamp_twin.scenario import Scenario, load_scenario

if TYPE_CHECKING:
    from sbamp_twin.runtime.sim_runner import RunResult, run_scenario
    from sbamp_twin.runtime.stack import Stack

__version__ = "0.1.0"

_LAZY = {
    "run_scenario": ("sbamp_twin.runtime.sim_runner", "run_scenario"),
    "RunResult": ("sbamp_twin.runtime.sim_runner", "RunResult"),
    "Stack": ("sbamp_twin.runtime.stack", "Stack"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'sbamp_twin' has no attribute {name!r}")


__all__ = [
    "F1TENTH",
    "CarParams",
    "Centerline",
    "ControllerState",
    "DriveCommand",
    "HardwareUnavailableError",
    "MapImportError",
    "Obstacle",
    "OccupancyGrid",
    "Odometry",
    "Path",
    "PlanResult",
    "Pose2D",
    "RunResult",
    "SbampError",
    "Scan",
    "Scenario",
    "ScenarioError",
    "Stack",
    "TrackError",
    "Twist2D",
    "UserInputError",
    "Waypoint",
    "load_scenario",
    "run_scenario",
]
