"""The controller interface the runtime calls at the control rate."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from sbamp_twin.messages import ControllerState, DriveCommand, FreeSpace, Odometry, PlanResult


@runtime_checkable
class Controller(Protocol):
    """A controller of the stack: ``arm`` is "sbamp" or "rrt_pure_pursuit".

    The runtime calls ``on_plan`` whenever a planning cycle ends (solved or not, after its
    modelled latency) and ``compute`` once per control step with the latest odometry and
    free-space snapshot (``free`` may be None before the first grid).
    """

    arm: str

    def on_plan(self, result: PlanResult, free: FreeSpace | None) -> None:
        """A new plan arrived (``result.path`` is None when the planner failed)."""
        ...

    def compute(
        self, odom: Odometry, free: FreeSpace | None, t: float
    ) -> tuple[DriveCommand, ControllerState]:
        """The drive command for control time ``t`` and what the controller decided."""
        ...

    def reset(self) -> None:
        """Forget every plan and internal state (a new episode)."""
        ...
