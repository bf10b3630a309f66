"""The multi-rate loop in sim time.

Physics steps at ``physics_dt`` (1 kHz); odometry, lidar (15 Hz), control (>= 60 Hz), the
planner (every ``planner_period_s``) and disturbances are events on one integer tick
axis, so rates never drift and a seed always gives the same run. Between events the world
advances several physics steps in one call.

Planner latency is modelled: a cycle takes its snapshot at tick k, computes at once, and
its result is delivered ``latency`` later (``fixed_s + iterations x per_iteration_s`` by
default, the measured compute time in ``wall`` mode) while the car keeps driving on the
previous plan. The planner is single-threaded: the next cycle starts when the period has
elapsed and the previous result was delivered.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Periodic:
    """Ticks of an event with period ``period_s`` on a ``dt`` grid: round(k * period / dt)."""

    period_s: float
    dt: float
    k: int = 0
    offset_ticks: int = 0

    @property
    def next_tick(self) -> int:
        return self.offset_ticks + round(self.k * self.period_s / self.dt)

    def due(self, tick: int) -> bool:
        return tick >= self.next_tick

    def advance(self, tick: int) -> None:
        """Move past ``tick`` (skipping missed ticks, e.g. while the planner was busy)."""
        while self.next_tick <= tick:
            self.k += 1


def latency_ticks(latency_s: float, dt: float) -> int:
    """A latency in whole physics ticks, at least one (a result is never instantaneous)."""
    return max(1, math.ceil(latency_s / dt - 1e-9))

