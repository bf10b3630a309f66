"""The Stack's clock: control ticks, planning cycles and the planner-latency model.

Shared by the simulator and by log replay, so both call the Stack in exactly the same
order at exactly the same ticks: within one tick, sensor messages first (odometry, then
scans), then a finished plan is delivered, then a new planning cycle may start, then the
control step runs. That is what makes a replayed log reproduce the run's commands.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from sbamp_twin.messages import ControllerState, DriveCommand, OccupancyGrid, PlanResult
from sbamp_twin.recording.base import NullRecorder, Recorder
from sbamp_twin.runtime.scheduler import Periodic, latency_ticks
from sbamp_twin.runtime.stack import PlanRequest
from sbamp_twin.scenario import Latency, Rates


class DrivenStack(Protocol):
    """What the driver calls: ``runtime.stack.Stack``, or the policy arm's ``PolicyStack``
    (whose ``plan_request`` is always None, so it is never asked to plan)."""

    def plan_request(self, t: float) -> PlanRequest | None: ...
    def run_planner(self, request: PlanRequest) -> PlanResult: ...
    def grid_message(self, stamp: float) -> OccupancyGrid: ...
    def on_plan(self, result: PlanResult) -> None: ...
    def control(self, t: float) -> tuple[DriveCommand, ControllerState]: ...


@dataclass
class PendingPlan:
    delivery_tick: int
    result: PlanResult
    latency_s: float


class StackDriver:
    def __init__(self, stack: DrivenStack, rates: Rates, latency: Latency, recorder: Recorder,
                 on_plan: Callable[[float, PlanResult, float], None] | None = None) -> None:
        self.stack = stack
        self.dt = rates.physics_dt
        self.latency = latency
        self.recorder = recorder
        self.control_clock = Periodic(1.0 / rates.control_hz, self.dt)
        self.plan_clock = Periodic(rates.planner_period_s, self.dt)
        self.pending: PendingPlan | None = None
        self._on_plan = on_plan
        self._log_grid = not isinstance(recorder, NullRecorder)
        # Extra latency of a cycle starting at t (a planner-stall fault), or None.
        self.extra_latency: Callable[[float], float] | None = None

    def plan_starts_at(self, tick: int) -> bool:
        return self.pending is None and self.plan_clock.due(tick)

    def next_tick(self) -> int:
        nxt = self.control_clock.next_tick
        other = self.pending.delivery_tick if self.pending else self.plan_clock.next_tick
        return min(nxt, other)

    def tick(self, tick: int) -> tuple[DriveCommand, ControllerState] | None:
        """Plan delivery, plan start and control for this tick; the command if one ran."""
        t = tick * self.dt
        if self.pending is not None and tick >= self.pending.delivery_tick:
            done, self.pending = self.pending, None
            self.stack.on_plan(done.result)
            if self._on_plan is not None:
                self._on_plan(t, done.result, done.latency_s)
            self.recorder.log_plan(done.result)
        if self.plan_starts_at(tick):
            self.pending = self._start_plan(t, tick)
            self.plan_clock.advance(tick)
        if not self.control_clock.due(tick):
            return None
        self.control_clock.advance(tick)
        command, state = self.stack.control(t)
        self.recorder.log_command(command, state)
        return command, state

    def _start_plan(self, t: float, tick: int) -> PendingPlan | None:
        request = self.stack.plan_request(t)
        if request is None:
            return None
        self.recorder.log_waypoint(request.waypoint)
        if self._log_grid:  # the recorders build the message only for grids they keep
            self.recorder.log_grid_from(self.stack.grid_message)
        result = self.stack.run_planner(request)
        if self.latency.mode == "model":
            latency = self.latency.fixed_s + result.iterations * self.latency.per_iteration_s
        else:
            latency = result.compute_time_s
        if self.extra_latency is not None:
            latency += self.extra_latency(t)
        return PendingPlan(tick + latency_ticks(latency, self.dt), result, latency)
