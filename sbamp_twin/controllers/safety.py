"""The safety layer between any controller and the actuators, in sim and on the car.

Every command passes ``SafetyLayer.filter`` once per control step, in this order:

1. **sanitise**: a non-finite speed becomes an immediate stop and a non-finite steering
   angle keeps the previous one (counted as ``watchdog``: the controller's inputs were bad);
2. **clamp** speed to [min_speed, max_speed] and steering to +-max_steer (``clamp``);
3. **rate limit** speed by max_accel and steering by max_steer_rate over the time since
   the previous filtered command (``rate_limit``);
4. **watchdog**: zero speed when the control clock is not finite or did not advance,
   when no usable scan or odometry arrived yet, or when the latest usable one is older
   than ``stale_timeout_s`` at the control time (``watchdog``);
5. **AEB**: zero speed when the instantaneous time-to-collision on the latest scan is
   below ``aeb_threshold`` (``aeb``); moving forward, only obstacles in the car's swept
   path count (``aeb_path_margin_m``).

Nothing is trusted that cannot be checked (``scan_check``): a scan with a broken or
mismatching header, too few valid beams, or a stamp that is not newer than the last one
is refused, and so is odometry with a non-finite stamp, pose or twist; a refused message
counts as a missing one, so the watchdog stops the car once the last usable one is
``stale_timeout_s`` old, and names the refusal as the reason. Inputs stamped more than
``max_future_stamp_s`` ahead of the control clock are dropped (a future stamp must never
keep the watchdog quiet). AEB also sees the obstacles of a refused scan with a sane
header: -inf and readings below range_min are obstacles at range_min.

The stops in 4 and 5 bypass the acceleration limit on purpose: stopping late is worse
than stopping hard, and the motor controller's own current limit shapes the braking.
Steering is always clamped and rate limited, also while stopping.

Counting: ``interventions[kind]`` counts control steps on which ``kind`` changed the
command; ``episodes[kind]`` counts onsets (a step with ``kind`` after a step without
it); ``stops[reason]`` counts stop episodes by named reason (``scan_timeout``,
``scan_too_few_valid_beams``, ``odometry_non_finite_pose``, ``clock_not_advancing``,
``aeb``, ...) and ``rejected`` the refused messages. ``report()`` returns all four; it is
what ``metrics.json`` carries as ``safety_interventions``. Episodes are the number to
read ("AEB fired twice"), steps tell how long the layer overrode the controller
(steps / control rate = seconds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.controllers.config import SafetyConfig
from sbamp_twin.controllers.scan_check import (
    ScanVerdict,
    check_header,
    check_odometry,
    scan_pass,
    verdict_of_counts,
    weak_limit,
)
from sbamp_twin.messages import DriveCommand, Odometry, Scan
from sbamp_twin.params import F1TENTH, CarParams

KINDS: tuple[str, ...] = ("clamp", "rate_limit", "watchdog", "aeb")
"""Intervention kinds, from the mildest to the most severe."""

_TOL = 1e-9  # changes smaller than this are float noise, not interventions
_MIN_YAW_SPEED = 0.1  # m/s; below it yaw rate / speed says nothing about the path
_TINY_CLOSING = 1e-6  # m/s; below this a beam is not approaching
# Odometry refusals that stop the car at once (not after stale_timeout_s): a pose or twist
# that is not a number says localisation has lost the car.
_LOST = ("non_finite_pose", "non_finite_twist")


@dataclass(frozen=True)
class _Beams:
    """AEB's view of a scan: per obstacle beam, cos(angle), the range left to contact
    with the car's body, and the obstacle point in base_link."""

    cos: NDArray[np.float64]
    to_contact: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]


_NO_BEAMS = _Beams(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))


def beam_exit_distance(
    angles: NDArray[np.float64], lidar_x: float, car: CarParams
) -> NDArray[np.float64]:
    """Distance from the lidar to where each beam leaves the car's footprint rectangle.

    The footprint is ``car.length`` x ``car.width`` centred ``car.footprint_x`` ahead of
    base_link; the lidar sits on the centre line at ``lidar_x``.
    """
    front = car.front_bumper_x - lidar_x
    rear = -car.rear_overhang - lidar_x
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, front / c, np.where(c < 0, rear / c, np.inf))
        ty = np.where(s != 0, car.half_width / np.abs(s), np.inf)
    # A lidar mounted outside the footprint would give negative distances: clip to 0.
    return np.maximum(np.minimum(tx, ty), 0.0)


def min_ttc(
    cos_angles: NDArray[np.float64], ranges_to_contact: NDArray[np.float64], speed: float,
    path: SweptPath | None = None,
) -> float:
    """Smallest instantaneous time-to-collision over the beams for a forward ``speed``.

    Range rate of a static point on a beam at angle a is -speed cos(a); only approaching
    beams (negative range rate) count, so beams behind when moving forward and beams in
    front when reversing are ignored. With a ``path`` and a forward speed, only beams whose
    obstacle lies in that swept path count. Returns +inf when nothing approaches.
    """
    cos_angles = np.ascontiguousarray(cos_angles, dtype=np.float64)
    ranges_to_contact = np.ascontiguousarray(ranges_to_contact, dtype=np.float64)
    if path is None or speed <= 0.0:  # every approaching beam (x, y unread)
        return float(_min_ttc(cos_angles, ranges_to_contact, cos_angles, cos_angles, False,
                              0.0, 0.0, 0.0, 0.0, float(speed), _TINY_CLOSING))
    return float(_min_ttc(cos_angles, ranges_to_contact, path.x, path.y, True,
                          path.curvature_min, path.curvature_max, path.half_width, path.slip,
                          float(speed), _TINY_CLOSING))


class SweptPath:
    """Where the car's body goes if it keeps driving forward on any curvature between
    ``curvature_min`` and ``curvature_max`` (1/m, about the rear axle), its velocity at
    ``slip`` rad from its heading: the fan of those arcs, widened by ``half_width``.
    ``x``, ``y`` are the beams' obstacle points in base_link."""

    def __init__(self, x: NDArray[np.float64], y: NDArray[np.float64], curvature_min: float,
                 curvature_max: float, half_width: float, slip: float = 0.0) -> None:
        self.x, self.y = x, y
        self.curvature_min, self.curvature_max = float(curvature_min), float(curvature_max)
        self.half_width, self.slip = float(half_width), float(slip)


@nb.njit(cache=True, nogil=True)
def _arc_offset(x: float, y: float, kappa: float) -> float:
    """Distance of (x, y) from the arc of curvature ``kappa`` leaving the origin along x."""
    if abs(kappa) < 1e-9:
        return abs(y)
    r = 1.0 / kappa  # the turning centre is at (0, r)
    return abs(math.hypot(x, y - r) - abs(r))


@nb.njit(cache=True, nogil=True)
def _in_path(x: float, y: float, k_min: float, k_max: float, half_width: float,
             cos_slip: float, sin_slip: float) -> bool:
    # into the frame of the velocity (heading + slip)
    u, w = x * cos_slip + y * sin_slip, -x * sin_slip + y * cos_slip
    d2 = u * u + w * w
    if u > 0.0 and d2 > 0.0 and k_min <= 2.0 * w / d2 <= k_max:
        return True  # on one of the arcs of the fan (2 w / d^2: the arc through the point)
    return (_arc_offset(u, w, k_min) <= half_width
            or _arc_offset(u, w, k_max) <= half_width)


@nb.njit(cache=True, nogil=True)
def _min_ttc(cos_angles: np.ndarray, ranges: np.ndarray, px: np.ndarray, py: np.ndarray,
             in_path_only: bool, k_min: float, k_max: float, half_width: float, slip: float,
             speed: float, tiny: float) -> float:
    # The numpy expression min(r[a] / c[a]) for a = (c = speed * cos) > tiny, in one pass
    # (twice per control step on 800 beams), over the beams whose obstacle point lies in
    # the swept path if ``in_path_only``; NaN propagates as in np.min (a NaN point is never
    # outside the path).
    best = math.inf
    cs, sn = math.cos(slip), math.sin(slip)
    for k in range(cos_angles.shape[0]):
        c = speed * cos_angles[k]
        if c > tiny:
            if in_path_only and not (math.isnan(px[k]) or math.isnan(py[k])) and not _in_path(
                    px[k], py[k], k_min, k_max, half_width, cs, sn):
                continue
            v = ranges[k] / c
            if math.isnan(v):
                return math.nan
            if v < best:
                best = v
    return best


@nb.njit(cache=True, nogil=True)
def _min_ttc_of_speeds(cos_angles: np.ndarray, ranges: np.ndarray, px: np.ndarray,
                       py: np.ndarray, has_path: bool, k_min: float, k_max: float,
                       half_width: float, slip: float, v0: float, use0: bool, v1: float,
                       use1: bool, tiny: float) -> float:
    """min(min_ttc(..., v0, path), min_ttc(..., v1, path)) over the speeds in use, as
    Python's ``min`` folds them from inf (a NaN result is passed over); the swept path
    only counts for a forward speed, as in ``min_ttc``."""
    best = math.inf
    for i in range(2):
        if not (use0 if i == 0 else use1):
            continue
        v = v0 if i == 0 else v1
        if has_path and v > 0.0:
            r = _min_ttc(cos_angles, ranges, px, py, True, k_min, k_max, half_width, slip, v,
                         tiny)
        else:
            r = _min_ttc(cos_angles, ranges, cos_angles, cos_angles, False, 0.0, 0.0, 0.0,
                         0.0, v, tiny)
        if r < best:
            best = r
    return best


class SafetyLayer:
    """Clamps, rate limits, a watchdog on inputs and clock, and iTTC emergency braking.

    Feed it every scan and odometry (``on_scan``, ``on_odometry``: they return whether the
    message was usable, so the caller can keep broken input away from the map and the
    controller) and pass each command through ``filter(cmd, t)``. Not thread-safe: call
    it from one thread (the control loop) or under the caller's lock.
    """

    def __init__(self, config: SafetyConfig | None = None, car: CarParams = F1TENTH) -> None:
        self.config = config if config is not None else SafetyConfig()
        self.car = car
        cfg = self.config
        self.max_speed = min(cfg.max_speed, car.max_speed)
        self.min_speed = max(cfg.min_speed, car.min_speed)
        self.max_steer = min(cfg.max_steer or car.max_steer, car.max_steer)
        self.max_steer_rate = min(cfg.max_steer_rate or car.max_steer_rate, car.max_steer_rate)
        self.max_accel = min(cfg.max_accel or car.max_accel, car.max_accel)
        self.lidar_x = car.lidar_x if cfg.lidar_x is None else cfg.lidar_x
        self.reset()

    def reset(self) -> None:
        """Forget inputs, the previous command and the counters (a new run)."""
        self.interventions: dict[str, int] = dict.fromkeys(KINDS, 0)
        self.episodes: dict[str, int] = dict.fromkeys(KINDS, 0)
        self.stops: dict[str, int] = {}  # stop episodes by reason
        self.rejected: dict[str, int] = {}  # refused messages by "scan_"/"odometry_" reason
        self.last_intervention: str | None = None  # the most severe kind on the last step
        self.last_stop_reason: str | None = None  # why the last step stopped the car
        self.last_detail: str = ""  # human-readable reasons of the last step, for logs
        self.last_min_ttc: float = math.inf
        self._active: set[str] = set()
        self._prev: DriveCommand | None = None
        self._steer_now = 0.0  # this step's steering after the limits (AEB's path)
        self._now: float | None = None  # the last finite control time
        self._scan_stamp: float | None = None  # of the last usable scan
        self._scan_reject: str | None = None  # why scans were refused since then
        self._odom: Odometry | None = None  # the last usable odometry
        self._odom_reject: str | None = None
        self._aeb_usable = _NO_BEAMS  # AEB's beams of the last usable scan
        self._aeb_refused = _NO_BEAMS  # obstacles of a refused scan whose header was sane
        self._table_key: tuple[float, float, int] | None = None  # see _beam_table
        self._table: tuple[NDArray[Any], ...] = ()

    # -- inputs -----------------------------------------------------------------------
    def on_scan(self, scan: Scan) -> ScanVerdict:
        """Check a scan; a usable one refreshes the watchdog and replaces AEB's beams."""
        cfg = self.config
        # check_scan and the AEB beams of a sane header in one compiled pass over the ranges
        verdict = check_header(scan, cfg.lidar, cfg.front_sector_rad)
        beams = _NO_BEAMS
        if verdict is None:
            n_valid, n_ahead, n_valid_ahead, *arrays = self._scan_pass(scan)
            beams = _Beams(*arrays)
            verdict = verdict_of_counts(scan.num_beams, n_valid, n_ahead, n_valid_ahead,
                                        cfg.min_valid_beam_fraction)
        if verdict.usable and self._scan_stamp is not None and scan.stamp <= self._scan_stamp:
            verdict = ScanVerdict("repeated_stamp", f"scan stamp {scan.stamp!r} is not newer "
                                  f"than the last one ({self._scan_stamp!r})", header_ok=True)
        if verdict.header_ok:
            if verdict.usable:
                self._aeb_usable, self._aeb_refused = beams, _NO_BEAMS
            else:
                self._aeb_refused = beams  # obstacles count, whatever else is wrong
        if verdict.usable:
            self._scan_stamp, self._scan_reject = float(scan.stamp), None
        else:
            self._reject("scan", verdict.reason or "invalid")
        return verdict

    def on_odometry(self, odom: Odometry) -> bool:
        """Check odometry; returns whether it was usable (finite, not older than the last)."""
        bad = check_odometry(odom)
        if bad is None and self._odom is not None and odom.stamp < self._odom.stamp:
            bad = ("stamp_went_backwards", f"odometry stamp {odom.stamp!r} < {self._odom.stamp!r}")
        if bad is not None:
            self._reject("odometry", bad[0])
            return False
        self._odom, self._odom_reject = odom, None
        return True

    # -- the filter ---------------------------------------------------------------------
    def filter(self, cmd: DriveCommand, t: float) -> DriveCommand:
        """The command to send at time ``t``: ``cmd`` made safe (see the module doc)."""
        active: list[str] = []
        reasons: list[str] = []
        prev = self._prev
        prev_speed = prev.speed if prev is not None else self._measured_speed_or_zero()
        prev_steer = prev.steering_angle if prev is not None else 0.0

        # 0. the clock must be finite and advance, or the rate limiter and watchdog lie
        clock = self._clock_fault(t)
        stamp = t if math.isfinite(t) else (self._now if self._now is not None else 0.0)
        if math.isfinite(t):
            self._now = t  # a clock that jumped back re-anchors here
            self._forget_future_inputs(t)

        speed, steer = float(cmd.speed), float(cmd.steering_angle)
        if not (math.isfinite(speed) and math.isfinite(steer)):
            active.append("watchdog")
            reasons.append("non-finite command")
            broken_speed = not math.isfinite(speed)
            speed = 0.0 if broken_speed else speed
            steer = steer if math.isfinite(steer) else prev_steer
        else:
            broken_speed = False

        # 2. clamps
        cs = min(max(speed, self.min_speed), self.max_speed)
        ct = min(max(steer, -self.max_steer), self.max_steer)
        if abs(cs - speed) > _TOL or abs(ct - steer) > _TOL:
            active.append("clamp")
            reasons.append(f"clamped speed {speed:.2f}->{cs:.2f}, steer {steer:.3f}->{ct:.3f}")
        speed, steer = cs, ct

        # 3. rate limits over the time since the previous filtered command
        # The first command starts from the measured speed and straight wheels (dt = 0).
        dt = 0.0 if prev is None or clock else min(t - prev.stamp, self.config.rate_dt_cap_s)
        ds, dd = self.max_accel * dt, self.max_steer_rate * dt
        rs = min(max(speed, prev_speed - ds), prev_speed + ds)
        rt = min(max(steer, prev_steer - dd), prev_steer + dd)
        # Clamp again: a previous speed from odometry may lie outside the limits.
        rs = min(max(rs, self.min_speed), self.max_speed)
        rt = min(max(rt, -self.max_steer), self.max_steer)
        if abs(rs - speed) > _TOL or abs(rt - steer) > _TOL:
            active.append("rate_limit")
            reasons.append(f"rate-limited speed {speed:.2f}->{rs:.2f}, steer {steer:.3f}->{rt:.3f}")
        speed, steer = rs, rt

        self._steer_now = steer
        # 4. watchdog (clock, command, inputs), then 5. AEB, which needs fresh inputs.
        # Stops count only when they change the command (a controller already asking for
        # zero speed was not overridden).
        stop = clock
        if stop is None and broken_speed:
            stop = ("command_not_finite", "")
        if stop is None:
            stop = self._stale_reason(t)
        self.last_min_ttc = math.nan
        kind = "watchdog"
        if stop is None and self.config.aeb_enabled:
            ttc = self._aeb_ttc(speed)
            self.last_min_ttc = ttc
            limit = self.aeb_threshold(max(abs(speed), abs(self._measured_speed_or_zero())))
            if ttc < limit:
                stop = ("aeb", f"AEB: time to collision {ttc:.2f} s < {limit:.2f} s")
                kind = "aeb"
        stop_reason = None
        if stop is not None:
            if speed != 0.0 or broken_speed:
                stop_reason = stop[0]
                if kind not in active:
                    active.append(kind)
                if stop[1]:
                    reasons.append(stop[1])
            speed = 0.0

        self._count(active, stop_reason)
        self.last_detail = "; ".join(reasons) if reasons else ""
        out = DriveCommand(
            stamp=stamp,
            speed=speed,
            steering_angle=steer,
            acceleration=_clip_abs(cmd.acceleration, self.max_accel),
            steering_angle_velocity=_clip_abs(cmd.steering_angle_velocity, self.max_steer_rate),
        )
        self._prev = out
        return out

    def report(self) -> dict[str, dict[str, int]]:
        """What ``metrics.json`` carries as ``safety_interventions``: control steps and
        onsets by kind (``steps``, ``episodes``), stop episodes by named reason (``stops``)
        and refused messages by reason (``rejected``)."""
        return {"steps": dict(self.interventions), "episodes": dict(self.episodes),
                "stops": dict(sorted(self.stops.items())),
                "rejected": dict(sorted(self.rejected.items()))}

    # -- internals ----------------------------------------------------------------------
    def _reject(self, source: str, reason: str) -> None:
        key = f"{source}_{reason}"
        self.rejected[key] = self.rejected.get(key, 0) + 1
        if source == "scan":
            self._scan_reject = reason
        else:
            self._odom_reject = reason

    def _scan_pass(self, scan: Scan) -> tuple:
        """``scan_pass`` of a scan whose header is sane: the counts and AEB's beams."""
        r = np.ascontiguousarray(scan.ranges)
        inf = math.inf
        lo = weak_limit(r, scan.range_min) if math.isfinite(scan.range_min) else -inf
        hi = weak_limit(r, scan.range_max) if math.isfinite(scan.range_max) else inf
        cos, sin, exit_d, ahead = self._beam_table(scan)
        return scan_pass(r, lo, hi, float(scan.range_min), float(scan.range_max), ahead, cos,
                         sin, exit_d, float(self.lidar_x))

    def _beam_table(self, scan: Scan) -> tuple[NDArray[Any], ...]:
        """cos, sin and footprint exit distance of every beam angle of ``scan``'s header,
        and whether it lies in the sector ahead, made once per header (a lidar keeps its
        header: only the ranges change)."""
        key = (float(scan.angle_min), float(scan.angle_increment), scan.num_beams)
        if self._table_key != key:
            angles = scan.angles()
            self._table = (np.cos(angles), np.sin(angles),
                           beam_exit_distance(angles, self.lidar_x, self.car),
                           np.abs(angles) <= self.config.front_sector_rad)
            self._table_key = key
        return self._table

    def _clock_fault(self, t: float) -> tuple[str, str] | None:
        if not math.isfinite(t):
            return "clock_not_finite", f"watchdog: control clock is {t!r}"
        if self._now is not None and t <= self._now:
            return "clock_not_advancing", f"watchdog: control clock {t!r} <= {self._now!r}"
        return None

    def _forget_future_inputs(self, t: float) -> None:
        """Inputs stamped ahead of the clock are not fresh, they are wrong: drop them, so
        they neither keep the watchdog quiet nor block the correctly stamped ones."""
        ahead = t + self.config.max_future_stamp_s
        if self._scan_stamp is not None and self._scan_stamp > ahead:
            self._scan_stamp = None
            self._aeb_usable = _NO_BEAMS
            self._reject("scan", "future_stamp")
        if self._odom is not None and self._odom.stamp > ahead:
            self._odom = None
            self._reject("odometry", "future_stamp")

    def _measured_speed_or_zero(self) -> float:
        if self._odom is None or not math.isfinite(self._odom.twist.vx):
            return 0.0
        return float(self._odom.twist.vx)

    def _stale_reason(self, t: float) -> tuple[str, str] | None:
        limit = self.config.stale_timeout_s
        if self._scan_stamp is None or t - self._scan_stamp > limit:
            if self._scan_reject is not None:
                key = f"scan_{self._scan_reject}"
            else:
                key = "no_scan_yet" if self._scan_stamp is None else "scan_timeout"
            age = "none usable yet" if self._scan_stamp is None else (
                f"last usable {t - self._scan_stamp:.3f} s ago (> {limit} s)")
            return key, f"watchdog: {key.replace('_', ' ')} ({age})"
        if self._odom_reject in _LOST:  # localisation says it is lost: stop now
            key = f"odometry_{self._odom_reject}"
            return key, f"watchdog: {key.replace('_', ' ')}"
        if self._odom is None or t - self._odom.stamp > limit:
            if self._odom_reject is not None:
                key = f"odometry_{self._odom_reject}"
            else:
                key = "no_odometry_yet" if self._odom is None else "odometry_timeout"
            age = "none usable yet" if self._odom is None else (
                f"last usable {t - self._odom.stamp:.3f} s ago (> {limit} s)")
            return key, f"watchdog: {key.replace('_', ' ')} ({age})"
        return None

    def input_fault(self, t: float) -> str | None:
        """Why the watchdog holds the car at time ``t`` for its inputs (``scan_timeout``,
        ``scan_too_few_valid_beams``, ``no_odometry_yet``, ...), or None when they are
        usable: what a node names in its log, whatever the controller asks for."""
        stale = self._stale_reason(t)
        return None if stale is None else stale[0]

    def aeb_threshold(self, speed: float) -> float:
        """s: the iTTC below which AEB brakes at ``speed``: the time to stop at the car's
        braking after the latency (iTTC = range / v, stopping needs range >= v t_latency +
        v^2 / (2 a)), plus a margin; never below ``aeb_ttc_s`` (the low-speed floor)."""
        cfg = self.config
        stop = cfg.aeb_latency_s + abs(speed) / (2.0 * self.car.max_decel) + cfg.aeb_margin_s
        return max(cfg.aeb_ttc_s, stop)

    def _aeb_ttc(self, commanded_speed: float) -> float:
        """Smallest iTTC over the measured and the commanded speed.

        The measured speed catches a car already moving at a wall; the commanded one stops
        a standing car from being driven into a wall it is touching. Speeds below
        ``aeb_min_speed`` are ignored so the car may stand or creep. A beam set whose
        iTTC is NaN (a NaN range) adds nothing, as in ``min(ttc, nan)``.
        """
        ttc = math.inf
        min_speed = self.config.aeb_min_speed
        v0 = self._measured_speed_or_zero()
        use0 = abs(v0) >= min_speed
        use1 = abs(commanded_speed) >= min_speed
        if not (use0 or use1):
            return ttc
        fan = self._path_fan()  # one per step: the same for every beam set and speed
        k_min, k_max, half_width, slip = (0.0, 0.0, 0.0, 0.0) if fan is None else fan
        for beams in (self._aeb_usable, self._aeb_refused):
            if beams.cos.shape[0]:
                # both speeds in one compiled call, each as min_ttc would take it
                ttc = min(ttc, float(_min_ttc_of_speeds(
                    beams.cos, beams.to_contact, beams.x, beams.y, fan is not None, k_min,
                    k_max, half_width, slip, v0, use0, float(commanded_speed), use1,
                    _TINY_CLOSING)))
        return ttc

    def _path_fan(self) -> tuple[float, float, float, float] | None:
        """The forward swept path as (curvature_min, curvature_max, half_width, slip): the
        fan of arcs between straight ahead and the commanded, the previous and the measured
        curvature (the wheels lag the command, a sliding car turns more or less than it
        steers: the car may be on any of them), along the measured velocity's direction (its
        sideslip). None with ``aeb_path_margin_m`` unset."""
        margin = self.config.aeb_path_margin_m
        if margin is None:
            return None
        L = self.car.wheelbase
        kappas = [0.0, math.tan(self._steer_now) / L]
        if self._prev is not None:
            kappas.append(math.tan(self._prev.steering_angle) / L)
        slip = 0.0
        odom = self._odom
        if odom is not None and odom.twist.vx > _MIN_YAW_SPEED:
            kappas.append(odom.twist.omega / odom.twist.vx)
            slip = math.atan2(odom.twist.vy, odom.twist.vx)
        return min(kappas), max(kappas), self.car.half_width + margin, slip

    def _count(self, active: list[str], stop_reason: str | None) -> None:
        if active:
            now = set(active)
            for kind in now:
                self.interventions[kind] += 1
                if kind not in self._active:
                    self.episodes[kind] += 1
            self.last_intervention = next((k for k in reversed(KINDS) if k in now), None)
        else:  # the usual step: nothing intervened
            now = set()
            self.last_intervention = None
        self._active = now
        if stop_reason is not None and stop_reason != self.last_stop_reason:
            self.stops[stop_reason] = self.stops.get(stop_reason, 0) + 1
        self.last_stop_reason = stop_reason


def _clip_abs(value: float, limit: float) -> float:
    if not math.isfinite(value):
        return 0.0
    return min(max(float(value), -limit), limit)
