"""Per-run metrics, accumulated while the run goes and written to ``metrics.json``.

Everything here is computed from sim-time quantities, so two runs with the same seed give
the same numbers; only the keys in ``WALL_CLOCK_KEYS`` depend on the machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sbamp_twin.centerline import Centerline
from sbamp_twin.messages import ControllerState, DriveCommand, FloatArray, PlanResult, Pose2D
from sbamp_twin.outputs import write_json
from sbamp_twin.planning.polyline_kernels import distance_to_polyline

WALL_CLOCK_KEYS = ("wall_time_s", "real_time_factor", "planner_compute_p50_s",
                   "planner_compute_p95_s")


def without_wall_clock(metrics: dict[str, Any]) -> dict[str, Any]:
    """A run's metrics without the keys that depend on the machine (``WALL_CLOCK_KEYS``,
    all top-level): what two runs of one seed must agree on."""
    return {k: v for k, v in metrics.items() if k not in WALL_CLOCK_KEYS}


def point_to_polyline_distance(p: FloatArray, line: FloatArray) -> float:
    """Distance from a point to a polyline of (N, 2) vertices."""
    if len(line) == 1:
        return float(np.linalg.norm(p - line[0]))
    line = np.ascontiguousarray(line, dtype=np.float64)
    return float(distance_to_polyline(float(p[0]), float(p[1]), line))


@dataclass
class DisturbanceRecord:
    kind: str
    magnitude: float
    t: float
    progress_at: float
    recovered: bool = False
    time_to_recover_s: float | None = None
    failed: str | None = None  # why it did not recover: "collision", "timeout", "run_ended"
    not_before: float | None = None  # no recovery before this time (a fault's end)
    details: dict[str, Any] = field(default_factory=dict)  # a fault's measurements

    def as_dict(self) -> dict[str, Any]:
        extra = {"fault": dict(self.details)} if self.details else {}
        return {**extra,
            "kind": self.kind,
            "magnitude": round(self.magnitude, 6),
            "t": round(self.t, 6),
            "recovered": self.recovered,
            "time_to_recover_s": None if self.time_to_recover_s is None
            else round(self.time_to_recover_s, 6),
            "failure": self.failed,
        }


@dataclass
class RunMetrics:
    """Accumulates a run. ``on_*`` hooks are called by the runner in sim-time order."""

    centerline: Centerline
    recovery_distance_m: float = 0.5
    recovery_progress_m: float = 0.5
    recovery_timeout_s: float = 20.0
    window_s: float = 3.0
    collisions: int = 0
    min_clearance_m: float = math.inf
    distance_m: float = 0.0
    progress_m: float = 0.0
    control_steps: int = 0
    valid_commands: int = 0
    plan_cycles: int = 0
    plans_solved: int = 0
    latencies: list[float] = field(default_factory=list)
    compute_times: list[float] = field(default_factory=list)
    tracking_sq: list[float] = field(default_factory=list)
    max_jump_speed: float = 0.0
    max_jump_steering: float = 0.0
    disturbances: list[DisturbanceRecord] = field(default_factory=list)
    solved_times: list[float] = field(default_factory=list)
    valid_times: list[float] = field(default_factory=list)
    _last_xy: FloatArray | None = None
    _last_s: float | None = None
    _last_cmd: DriveCommand | None = None
    _handoff_pending: bool = False
    _path: FloatArray | None = None
    _seg: int | None = None  # centerline segment of the last pose (search hint)

    @property
    def arc_length(self) -> float | None:
        """Centerline arc length at the last pose (None before the first)."""
        return self._last_s

    # -- hooks ----------------------------------------------------------------------------
    def on_pose(self, t: float, pose: Pose2D) -> None:
        xy = pose.xy
        s, lateral, self._seg = self.centerline.project(xy, hint=self._seg)
        if self._last_xy is not None:
            d = xy - self._last_xy  # np.linalg.norm's own arithmetic, without its wrapper
            self.distance_m += math.sqrt(d.dot(d))
            self.progress_m += self.centerline.progress(self._last_s or 0.0, s)
        self._last_xy, self._last_s = xy, s
        for rec in self.disturbances:
            if rec.recovered or rec.failed:
                continue
            if t - rec.t > self.recovery_timeout_s:
                rec.failed = "timeout"
            elif rec.not_before is not None and t < rec.not_before:
                continue
            elif (abs(lateral) <= self.recovery_distance_m
                  and self.progress_m - rec.progress_at >= self.recovery_progress_m):
                rec.recovered, rec.time_to_recover_s = True, t - rec.t

    def on_teleported(self, pose: Pose2D) -> None:
        """A teleport is not driving: restart the odometer's reference point."""
        s, _, _ = self.centerline.project(pose.xy)
        self._last_xy = pose.xy
        if self._last_s is not None:
            self.progress_m += self.centerline.progress(self._last_s, s)
        self._last_s = s

    def on_disturbance(self, t: float, kind: str, magnitude: float) -> None:
        self.disturbances.append(DisturbanceRecord(kind, magnitude, t, self.progress_m))

    def on_collision(self, t: float) -> None:
        self.collisions += 1
        for rec in self.disturbances:
            if not rec.recovered and not rec.failed:
                rec.failed = "collision"

    def on_clearance(self, clearance: float) -> None:
        self.min_clearance_m = min(self.min_clearance_m, clearance)

    def on_plan(self, t: float, result: PlanResult, latency_s: float) -> None:
        self.plan_cycles += 1
        self.latencies.append(latency_s)
        self.compute_times.append(result.compute_time_s)
        if result.path is not None:
            self.plans_solved += 1
            self.solved_times.append(t)
            self._path = result.path.points
            self._handoff_pending = True

    def on_command(self, pose: Pose2D, command: DriveCommand, state: ControllerState) -> None:
        self.control_steps += 1
        if state.valid_reference:
            self.valid_commands += 1
            self.valid_times.append(command.stamp)
        if self._path is not None and state.valid_reference:
            self.tracking_sq.append(point_to_polyline_distance(pose.xy, self._path) ** 2)
        if self._handoff_pending and self._last_cmd is not None:
            self.max_jump_speed = max(self.max_jump_speed,
                                      abs(command.speed - self._last_cmd.speed))
            self.max_jump_steering = max(
                self.max_jump_steering,
                abs(command.steering_angle - self._last_cmd.steering_angle))
        self._handoff_pending = False
        self._last_cmd = command

    def _post_disturbance_rates(self, duration_s: float) -> dict[str, float | None]:
        """Mean planner-solution and valid-command rates over ``window_s`` after each
        disturbance (the quantities of the paper's first experiment)."""
        plan_rates, cmd_rates = [], []
        for rec in self.disturbances:
            t1 = min(rec.t + self.window_s, duration_s)
            if t1 <= rec.t:
                continue
            plan_rates.append(_rate_in_window(self.solved_times, rec.t, t1))
            cmd_rates.append(_rate_in_window(self.valid_times, rec.t, t1))
        return {
            "post_disturbance_planner_solution_rate_hz":
                _round(float(np.mean(plan_rates))) if plan_rates else None,
            "post_disturbance_valid_command_rate_hz":
                _round(float(np.mean(cmd_rates))) if cmd_rates else None,
            "post_disturbance_window_s": self.window_s,
        }

    # -- summary --------------------------------------------------------------------------
    def summary(self, duration_s: float) -> dict[str, Any]:
        for rec in self.disturbances:
            if not rec.recovered and not rec.failed:
                rec.failed = "run_ended"
        lat = np.asarray(self.latencies) if self.latencies else np.array([math.nan])
        comp = np.asarray(self.compute_times) if self.compute_times else np.array([math.nan])
        dur = max(duration_s, 1e-9)
        recovered = sum(r.recovered for r in self.disturbances)
        return {
            "duration_s": round(duration_s, 6),
            "distance_m": round(self.distance_m, 6),
            "progress_m": round(self.progress_m, 6),
            "collisions": self.collisions,
            "min_clearance_m": None if math.isinf(self.min_clearance_m)
            else round(self.min_clearance_m, 6),
            "disturbances": [r.as_dict() for r in self.disturbances],
            "disturbances_recovered": recovered,
            "recovery_rate": None if not self.disturbances
            else round(recovered / len(self.disturbances), 6),
            "planner_cycles": self.plan_cycles,
            "planner_solved": self.plans_solved,
            "planner_solution_rate_hz": round(self.plans_solved / dur, 6),
            "valid_command_rate_hz": round(self.valid_commands / dur, 6),
            "command_rate_hz": round(self.control_steps / dur, 6),
            "planner_latency_p50_s": _round(np.percentile(lat, 50)),
            "planner_latency_p95_s": _round(np.percentile(lat, 95)),
            "planner_compute_p50_s": _round(np.percentile(comp, 50)),
            "planner_compute_p95_s": _round(np.percentile(comp, 95)),
            "tracking_error_rms_m": _round(math.sqrt(float(np.mean(self.tracking_sq))))
            if self.tracking_sq else None,
            **self._post_disturbance_rates(duration_s),
            "faults_by_kind": fault_summary(self.disturbances),
            "max_command_jump": {"speed": round(self.max_jump_speed, 6),
                                 "steering": round(self.max_jump_steering, 6)},
        }


def fault_summary(records: list[DisturbanceRecord]) -> dict[str, dict[str, Any]]:
    """Per fault kind: how many, recovered, collisions during them, and the worst (max)
    time to a stop command, time to standstill and distance driven blind."""
    out: dict[str, dict[str, Any]] = {}
    for rec in records:
        if not rec.details:
            continue
        d = rec.details
        agg = out.setdefault(rec.kind, {"count": 0, "recovered": 0, "collisions": 0,
                                        "max_time_to_stop_command_s": None,
                                        "max_time_to_standstill_s": None,
                                        "max_distance_blind_m": None})
        agg["count"] += 1
        agg["recovered"] += int(rec.recovered)
        agg["collisions"] += int(d.get("collisions_during") or 0)
        for key, src in (("max_time_to_stop_command_s", "time_to_stop_command_s"),
                         ("max_time_to_standstill_s", "time_to_standstill_s"),
                         ("max_distance_blind_m", "distance_blind_m")):
            v = d.get(src)
            if v is not None:
                agg[key] = v if agg[key] is None else max(agg[key], v)
    return out


def _rate_in_window(times: list[float], t0: float, t1: float) -> float:
    arr = np.asarray(times)
    return float(np.count_nonzero((arr >= t0) & (arr < t1))) / max(t1 - t0, 1e-9)


def _round(x: float) -> float | None:
    return None if not math.isfinite(float(x)) else round(float(x), 6)


def write_metrics(path: Path, metrics: dict[str, Any]) -> None:
    """Write atomically (a sweep stopped mid-write never leaves a torn metrics.json) and as
    strict JSON (a non-finite number is written as null)."""
    write_json(path, metrics, sort_keys=True)
