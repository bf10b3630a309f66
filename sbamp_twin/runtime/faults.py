"""Sensor and actuator faults as scenario disturbances, so robustness is measured.

Each fault is a typed disturbance (``kind``) that starts at ``at`` and lasts
``duration_s``; every number is checked finite and in a physical range on load:

- ``lidar_blackout``: no scans arrive;
- ``lidar_freeze``: the last scan before the onset is sent again and again, with its
  old stamp (a hung driver);
- ``beam_dropout``: a ``fraction`` of each scan's beams read ``value`` (NaN or -inf);
- ``scan_defect``: every scan is broken in one way (all NaN, all 0.0, all -1, half NaN,
  no beams, a NaN angle_increment or range_max);
- ``odometry_dropout``: no odometry arrives;
- ``pose_jump``: the odometry pose is offset by (dx, dy, dtheta) in the map frame (a
  localisation jump); the car itself does not move;
- ``planner_stall``: plans started during the fault are delivered ``delay_s`` late;
- ``lost_drive``: drive commands never reach the car; like ackermann_mux on
  f1tenth_system, the car stops by itself ``timeout_s`` after the last command it got;
- ``steering_bias``: the steering servo turns ``bias_rad`` more than commanded;
- ``weak_motor``: the drive reaches only ``strength`` of the commanded speed and of the
  car's acceleration.

``fault_campaign`` draws a mix of pose disturbances (lateral and heading teleports, as the
scenario's ``campaign``) and faults from the scenario's seed, so one scenario runs many.

``FaultInjector`` applies the active faults in the simulator's tick loop (the runner calls
one hook per message) and measures each one: time from the onset to a zero-speed command
reaching the car and to standstill, distance driven while blind, collisions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Annotated, Any, Literal, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict, model_validator

from sbamp_twin.messages import DriveCommand, Odometry, Pose2D, Scan, wrap_angle

STANDSTILL_MPS = 0.05  # m/s: below this the car counts as standing
Trigger = Literal["time", "before_planning_cycle"]


class _Fault(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    at: float = Field(ge=0, le=3600)
    trigger: Trigger = "time"
    duration_s: float = Field(gt=0, le=60)

    @property
    def blind(self) -> bool:
        """Whether the stack cannot see (or locate itself) while the fault lasts."""
        return False

    @property
    def magnitude(self) -> float:
        """How the metrics size the fault (its duration unless said otherwise)."""
        return self.duration_s


class LidarBlackout(_Fault):
    kind: Literal["lidar_blackout"]

    @property
    def blind(self) -> bool:
        return True


class LidarFreeze(_Fault):
    kind: Literal["lidar_freeze"]

    @property
    def blind(self) -> bool:
        return True


class BeamDropout(_Fault):
    kind: Literal["beam_dropout"]
    fraction: float = Field(gt=0, le=1)
    value: Literal["nan", "-inf"] = "nan"

    @property
    def blind(self) -> bool:
        # Above this share of NaN beams the safety layer refuses the scans (its default
        # min_valid_beam_fraction of 0.75); -inf beams are obstacles, not blindness.
        return self.value == "nan" and self.fraction > 0.25

    @property
    def magnitude(self) -> float:
        return self.fraction


Defect = Literal["all_nan", "all_zero", "all_minus_one", "half_nan", "no_beams",
                 "nan_angle_increment", "nan_range_max"]
DEFECTS: tuple[Defect, ...] = get_args(Defect)


class ScanDefect(_Fault):
    kind: Literal["scan_defect"]
    defect: Defect

    @property
    def blind(self) -> bool:
        return True


class OdometryDropout(_Fault):
    kind: Literal["odometry_dropout"]

    @property
    def blind(self) -> bool:
        return True


class PoseJump(_Fault):
    kind: Literal["pose_jump"]
    dx: float = Field(0.0, ge=-5, le=5)
    dy: float = Field(0.0, ge=-5, le=5)
    dtheta: float = Field(0.0, ge=-math.pi, le=math.pi)

    @property
    def magnitude(self) -> float:
        return math.hypot(self.dx, self.dy)


class PlannerStall(_Fault):
    kind: Literal["planner_stall"]
    delay_s: float = Field(gt=0, le=10)


class LostDrive(_Fault):
    kind: Literal["lost_drive"]
    timeout_s: float = Field(0.2, gt=0, le=2)  # ackermann_mux's input timeout


class SteeringBias(_Fault):
    kind: Literal["steering_bias"]
    bias_rad: float = Field(ge=-0.2, le=0.2)

    @property
    def magnitude(self) -> float:
        return abs(self.bias_rad)


class WeakMotor(_Fault):
    kind: Literal["weak_motor"]
    strength: float = Field(gt=0, le=1)

    @property
    def magnitude(self) -> float:
        return self.strength


FAULT_TYPES = (LidarBlackout, LidarFreeze, BeamDropout, ScanDefect, OdometryDropout,
               PoseJump, PlannerStall, LostDrive, SteeringBias, WeakMotor)
Fault = (LidarBlackout | LidarFreeze | BeamDropout | ScanDefect | OdometryDropout | PoseJump
         | PlannerStall | LostDrive | SteeringBias | WeakMotor)
CampaignKind = Literal["translation", "rotation", "lidar_blackout", "lidar_freeze",
                       "beam_dropout", "scan_defect", "odometry_dropout", "pose_jump",
                       "planner_stall", "lost_drive", "steering_bias", "weak_motor"]
# Each fault type's ``kind``, read off its Literal annotation.
FAULT_KINDS: tuple[CampaignKind, ...] = tuple(get_args(t.model_fields["kind"].annotation)[0]
                                              for t in FAULT_TYPES)
POSE_KINDS: tuple[CampaignKind, ...] = ("translation", "rotation")


class FaultCampaign(BaseModel):
    """Random pose disturbances and faults, drawn from the scenario's seed: ``count``
    items from ``at`` on, ``min_spacing_s``..``max_spacing_s`` apart, cycling through
    ``kinds``; the parameters of each are drawn from the ranges in ``draw_fault``."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    kind: Literal["fault_campaign"]
    at: float = Field(5.0, ge=0, le=3600)
    trigger: Trigger = "time"
    count: int = Field(ge=1, le=1000)
    min_spacing_s: float = Field(6.0, gt=0, le=600)
    max_spacing_s: float = Field(9.0, gt=0, le=600)
    # YAML gives lists: tuples accept them (the rest is strict, as the scenario's models)
    kinds: Annotated[tuple[CampaignKind, ...], Strict(False)] = (*POSE_KINDS, *FAULT_KINDS)
    translation_m: Annotated[tuple[float, float], Strict(False)] = (0.3, 0.7)
    rotation_rad: Annotated[tuple[float, float], Strict(False)] = (0.4, 1.2)

    @model_validator(mode="after")
    def _ranges(self) -> FaultCampaign:
        if self.max_spacing_s < self.min_spacing_s:
            raise ValueError("max_spacing_s must be >= min_spacing_s")
        if not self.kinds:
            raise ValueError("kinds must name at least one kind")
        for name, top in (("translation_m", 3.0), ("rotation_rad", math.pi)):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi <= top:
                raise ValueError(f"{name} must be [low, high] with 0 <= low <= high <= {top}")
        return self


Disturbance = Annotated[Fault | FaultCampaign, Field(discriminator="kind")]
"""Every disturbance kind this module adds to the scenario's union."""


def draw_fault(kind: str, at: float, rng: np.random.Generator) -> Fault:
    """One fault of ``kind`` at ``at`` with random parameters in ranges the stack should
    survive without a collision (blind faults up to 2 s, stalls and drifts longer)."""
    u = rng.uniform
    dur = float(u(0.3, 2.0))
    if kind == "lidar_blackout":
        return LidarBlackout(kind="lidar_blackout", at=at, duration_s=dur)
    if kind == "lidar_freeze":
        return LidarFreeze(kind="lidar_freeze", at=at, duration_s=dur)
    if kind == "beam_dropout":
        value: Literal["nan", "-inf"] = "nan" if rng.random() < 0.5 else "-inf"
        return BeamDropout(kind="beam_dropout", at=at, duration_s=dur,
                           fraction=float(u(0.05, 0.6)), value=value)
    if kind == "scan_defect":
        defect = DEFECTS[int(rng.integers(len(DEFECTS)))]
        return ScanDefect(kind="scan_defect", at=at, duration_s=dur, defect=defect)
    if kind == "odometry_dropout":
        return OdometryDropout(kind="odometry_dropout", at=at, duration_s=dur)
    if kind == "pose_jump":
        r, a = float(u(0.1, 0.5)), float(u(-math.pi, math.pi))
        return PoseJump(kind="pose_jump", at=at, duration_s=dur, dx=r * math.cos(a),
                        dy=r * math.sin(a), dtheta=float(u(-0.3, 0.3)))
    if kind == "planner_stall":
        return PlannerStall(kind="planner_stall", at=at, duration_s=float(u(0.5, 3.0)),
                            delay_s=float(u(0.3, 1.5)))
    if kind == "lost_drive":
        return LostDrive(kind="lost_drive", at=at, duration_s=float(u(0.1, 1.0)))
    if kind == "steering_bias":
        sign = 1.0 if rng.random() < 0.5 else -1.0
        return SteeringBias(kind="steering_bias", at=at, duration_s=float(u(1.0, 4.0)),
                            bias_rad=sign * float(u(0.02, 0.1)))
    if kind == "weak_motor":
        return WeakMotor(kind="weak_motor", at=at, duration_s=float(u(2.0, 6.0)),
                         strength=float(u(0.3, 0.8)))
    raise ValueError(f"unknown fault kind {kind!r}")


# -- injection ------------------------------------------------------------------------------
def break_scan(scan: Scan, defect: str) -> Scan:
    """``scan`` with one of the ``DEFECTS``."""
    n = scan.num_beams
    if defect == "all_nan":
        return replace(scan, ranges=np.full(n, np.nan, np.float32))
    if defect == "all_zero":
        return replace(scan, ranges=np.zeros(n, np.float32))
    if defect == "all_minus_one":
        return replace(scan, ranges=np.full(n, -1.0, np.float32))
    if defect == "half_nan":
        r = scan.ranges.copy()
        r[::2] = np.nan
        return replace(scan, ranges=r)
    if defect == "no_beams":
        return replace(scan, ranges=np.zeros(0, np.float32))
    if defect == "nan_angle_increment":
        return replace(scan, angle_increment=math.nan)
    if defect == "nan_range_max":
        return replace(scan, range_max=math.nan)
    raise ValueError(f"unknown scan defect {defect!r}")


@dataclass
class _Active:
    fault: Fault
    start: float
    end: float
    record: Any  # the metrics' DisturbanceRecord (its ``details`` get the measurements)
    last_xy: Any = None
    stop_command_t: float | None = None
    standstill_t: float | None = None
    blind_distance: float = 0.0
    collisions: int = 0
    frozen: Scan | None = None

    def finish(self) -> None:
        d = self.record.details
        d["blind"] = self.fault.blind
        d["time_to_stop_command_s"] = _rel(self.stop_command_t, self.start)
        d["time_to_standstill_s"] = _rel(self.standstill_t, self.start)
        d["distance_blind_m"] = round(self.blind_distance, 6) if self.fault.blind else None
        d["collisions_during"] = self.collisions


def _rel(t: float | None, t0: float) -> float | None:
    return None if t is None else round(t - t0, 6)


@dataclass
class FaultInjector:
    """Applies the active faults to the messages of the tick loop and measures them."""

    rng: np.random.Generator
    active: list[_Active] = field(default_factory=list)
    watched: list[_Active] = field(default_factory=list)  # still measured after the end
    _last_scan: Scan | None = None
    _last_applied_t: float | None = None
    _last_applied: DriveCommand | None = None

    def start(self, fault: Fault, t: float, record: Any) -> None:
        item = _Active(fault, t, t + fault.duration_s, record, frozen=self._last_scan)
        record.not_before = item.end  # a fault is recovered from only once it is over
        record.details["duration_s"] = round(fault.duration_s, 6)
        item.finish()
        self.active.append(item)
        self.watched.append(item)

    def _now(self, t: float, kind: type | tuple[type, ...]) -> list[_Active]:
        self.active = [a for a in self.active if t < a.end - 1e-12]
        return [a for a in self.active if isinstance(a.fault, kind)]

    # -- hooks (one per message) --------------------------------------------------------
    def scan(self, scan: Scan, t: float) -> Scan | None:
        """The scan the stack receives (None: none arrives)."""
        out: Scan | None = scan
        for a in self._now(t, (LidarBlackout, LidarFreeze, BeamDropout, ScanDefect)):
            f = a.fault
            if out is None:
                break
            if isinstance(f, LidarBlackout):
                out = None
            elif isinstance(f, LidarFreeze):
                out = a.frozen  # None when no scan came before: nothing to repeat
            elif isinstance(f, BeamDropout):
                r = out.ranges.copy()
                hit = self.rng.random(r.shape[0]) < f.fraction
                r[hit] = np.nan if f.value == "nan" else -np.inf
                out = replace(out, ranges=r)
            elif isinstance(f, ScanDefect):
                out = break_scan(out, f.defect)
        if out is scan:
            self._last_scan = scan
        return out

    def odometry(self, odom: Odometry, t: float) -> Odometry | None:
        out: Odometry | None = odom
        for a in self._now(t, (OdometryDropout, PoseJump)):
            f = a.fault
            if isinstance(f, OdometryDropout) or out is None:
                out = None
            elif isinstance(f, PoseJump):
                p = out.pose
                out = replace(out, pose=Pose2D(p.x + f.dx, p.y + f.dy,
                                               wrap_angle(p.theta + f.dtheta)))
        return out

    def plan_delay(self, t: float) -> float:
        """Extra latency (s) of a planning cycle that starts at ``t``."""
        return sum((f.delay_s for a in self._now(t, PlannerStall)
                    if isinstance(f := a.fault, PlannerStall)), 0.0)

    def drive(self, cmd: DriveCommand, t: float, max_accel: float) -> DriveCommand | None:
        """The command that reaches the car's actuators (None: the car keeps the last)."""
        out: DriveCommand | None = cmd
        for a in self._now(t, (LostDrive, SteeringBias, WeakMotor)):
            f = a.fault
            if out is None:
                break
            if isinstance(f, LostDrive):
                out = None
                last = self._last_applied
                if (self._last_applied_t is not None and last is not None and last.speed != 0.0
                        and t - self._last_applied_t >= f.timeout_s):
                    out = DriveCommand(t, 0.0, last.steering_angle)  # the mux timed out
            elif isinstance(f, SteeringBias):
                out = replace(out, steering_angle=out.steering_angle + f.bias_rad)
            elif isinstance(f, WeakMotor):
                out = replace(out, speed=out.speed * f.strength,
                              acceleration=max_accel * f.strength)
        if out is not None:
            if out is cmd or not any(isinstance(a.fault, LostDrive) for a in self.active):
                self._last_applied_t = t
            self._last_applied = out
            for a in self.watched:
                if a.stop_command_t is None and t >= a.start and out.speed == 0.0:
                    a.stop_command_t = t
        return out

    def observe(self, t: float, xy: Any, speed: float) -> None:
        """The car's true position and speed (odometry rate), for the measurements."""
        keep = []
        for a in self.watched:
            if a.last_xy is not None and t <= a.end + 1e-12 and a.fault.blind:
                a.blind_distance += float(np.hypot(*(np.asarray(xy) - a.last_xy)))
            a.last_xy = np.asarray(xy, dtype=np.float64)
            if a.standstill_t is None and abs(speed) < STANDSTILL_MPS:
                a.standstill_t = t
            a.finish()
            rec = a.record
            if not (rec.recovered or rec.failed) or t <= a.end:
                keep.append(a)
        self.watched = keep

    def on_collision(self, t: float) -> None:
        for a in self.watched:
            a.collisions += 1
            a.finish()

    def on_teleported(self, xy: Any) -> None:
        """A teleport is not driving: restart the distance reference."""
        for a in self.watched:
            a.last_xy = np.asarray(xy, dtype=np.float64)
