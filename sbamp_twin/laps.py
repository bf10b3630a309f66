"""Lap metrics on closed tracks: lap time, speeds, lateral acceleration, AEB, clearance.

A lap ends each time the car's centerline progress (``RunMetrics.progress_m``, teleports
included as the projection moves) passes another multiple of the track length. The first
lap includes the standing start. Samples arrive at odometry rate in sim-time order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any


@dataclass
class _Lap:
    t0: float
    distance_m: float = 0.0
    max_speed: float = 0.0
    max_lateral_accel: float = 0.0
    aeb_episodes: int = 0
    collisions: int = 0
    min_clearance_m: float = math.inf
    speed_sum: float = 0.0
    samples: int = 0


@dataclass
class LapMetrics:
    """Accumulates laps; ``summary()`` goes into metrics.json as ``laps``."""

    track_length_m: float
    laps: list[dict[str, Any]] = field(default_factory=list)
    _cur: _Lap | None = None
    _aeb_seen: int = 0

    def on_sample(self, t: float, progress_m: float, distance_m: float, speed: float,
                  yaw_rate: float) -> None:
        """The true state at one odometry tick (speed m/s, yaw rate rad/s)."""
        if self._cur is None:
            self._cur = _Lap(t0=t, distance_m=-distance_m)
        lap = self._cur
        lap.max_speed = max(lap.max_speed, abs(speed))
        lap.max_lateral_accel = max(lap.max_lateral_accel, abs(speed * yaw_rate))
        lap.speed_sum += abs(speed)
        lap.samples += 1
        if progress_m >= (len(self.laps) + 1) * self.track_length_m:
            self._close(t, distance_m)
            self._cur = _Lap(t0=t, distance_m=-distance_m)

    def on_aeb_episodes(self, total: int) -> None:
        """The safety layer's running count of AEB episodes."""
        if self._cur is not None and total > self._aeb_seen:
            self._cur.aeb_episodes += total - self._aeb_seen
        self._aeb_seen = total

    def on_collision(self) -> None:
        if self._cur is not None:
            self._cur.collisions += 1

    def on_clearance(self, clearance: float) -> None:
        if self._cur is not None:
            self._cur.min_clearance_m = min(self._cur.min_clearance_m, clearance)

    def _close(self, t: float, distance_m: float) -> None:
        lap = self._cur
        assert lap is not None
        time_s = t - lap.t0
        dist = distance_m + lap.distance_m
        self.laps.append({
            "start_s": round(lap.t0, 4),
            "lap_time_s": round(time_s, 4),
            "mean_speed": round(dist / time_s, 4) if time_s > 0 else None,
            "max_speed": round(lap.max_speed, 4),
            "max_lateral_accel": round(lap.max_lateral_accel, 4),
            "aeb_episodes": lap.aeb_episodes,
            "collisions": lap.collisions,
            "min_clearance_m": None if math.isinf(lap.min_clearance_m)
            else round(lap.min_clearance_m, 4),
        })

    def summary(self) -> dict[str, Any]:
        """Completed laps, and over the flying laps (every lap after the first; the first
        one if it is the only one) the best lap time and the worst AEB and clearance."""
        flying = self.laps[1:] or self.laps
        return {
            "laps": list(self.laps),
            "laps_completed": len(self.laps),
            "best_lap_time_s": min((lap["lap_time_s"] for lap in flying), default=None),
            "flying_lap_mean_speed": round(sum(lap["mean_speed"] or 0.0 for lap in flying)
                                           / len(flying), 4) if flying else None,
            "max_aeb_episodes_per_lap": max((lap["aeb_episodes"] for lap in flying),
                                            default=None),
        }
