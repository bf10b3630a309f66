"""The controller interface the runtime calls at the control rate."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from sbamp_twin.messages import (
    Arm,
    ControllerState,
    DriveCommand,
    FreeSpace,
    Odometry,
    PlanResult,
)


@runtime_checkable
class Controller(Protocol):
    """A controller of the stack: ``arm`` is "sbamp" or "rrt_pure_pursuit".

    The runtime calls ``on_plan`` whenever a planning cycle ends (solved or not, after its
    modelled latency) and ``compute`` once per control step with the latest odometry and
    free-space snapshot (``free`` may be None before the first grid).

    ``on_plan`` is ``adopt_plan(prepare_plan(result), free)``. The split lets the car's
    node do the expensive part (fitting models to the path) in the planner thread while
    the control timer keeps running: ``prepare_plan`` reads only the configuration and
    the result, so it may run concurrently with ``compute``; ``adopt_plan`` is short and
    runs under the caller's lock.
    """

    arm: Arm

    def prepare_plan(self, result: PlanResult) -> Any:
        """What a new plan becomes (``result.path`` is None when the planner failed);
        touches no state ``compute`` uses."""
        ...

    def adopt_plan(self, prepared: Any, free: FreeSpace | None) -> None:
        """Make a prepared plan the one ``compute`` follows."""
        ...

    def on_plan(self, result: PlanResult, free: FreeSpace | None) -> None:
        """A new plan arrived: ``adopt_plan(prepare_plan(result), free)``."""
        ...

    def compute(
        self, odom: Odometry, free: FreeSpace | None, t: float
    ) -> tuple[DriveCommand, ControllerState]:
        """The drive command for control time ``t`` and what the controller decided."""
        ...

    def reset(self) -> None:
        """Forget every plan and internal state (a new episode)."""
        ...
