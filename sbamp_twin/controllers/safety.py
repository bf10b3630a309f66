"""The safety layer between any controller and the actuators, in sim and on the car.

Every command passes ``SafetyLayer.filter`` once per control step, in this order:

1. **sanitise**: a non-finite speed becomes an immediate stop and a non-finite steering
   angle keeps the previous one (counted as ``watchdog``: the controller's inputs were bad);
2. **clamp** speed to [min_speed, max_speed] and steering to +-max_steer (``clamp``);
3. **rate limit** speed by max_accel and steering by max_steer_rate over the time since
   the previous filtered command (``rate_limit``);
4. **watchdog**: zero speed when no scan or odometry arrived yet, when the latest one is
   older than ``stale_timeout_s`` at the control time, or when the pose or twist is not
   finite (``watchdog``);
5. **AEB**: zero speed when the instantaneous time-to-collision on the latest scan is
   below ``aeb_ttc_s`` (``aeb``).

The stops in 4 and 5 bypass the acceleration limit on purpose: stopping late is worse
than stopping hard, and the motor controller's own current limit shapes the braking.
Steering is always clamped and rate limited, also while stopping.

Counting: ``interventions[kind]`` counts control steps on which ``kind`` changed the
command; ``episodes[kind]`` counts onsets (a step with ``kind`` after a step without
it). ``report()`` returns both; it is what ``metrics.json`` carries as
``safety_interventions``, and episodes are the number to read ("AEB fired twice"),
steps tell how long the layer overrode the controller (steps / control rate = seconds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

from sbamp_twin.messages import DriveCommand, Odometry, Scan
from sbamp_twin.params import F1TENTH, CarParams

KINDS: tuple[str, ...] = ("clamp", "rate_limit", "watchdog", "aeb")
"""Intervention kinds, from the mildest to the most severe."""

_TOL = 1e-9  # changes smaller than this are float noise, not interventions
_TINY_CLOSING = 1e-6  # m/s; below this a beam is not approaching


@dataclass(frozen=True)
class SafetyConfig:
    """Limits of the safety layer. The effective limits are the tighter of these and the
    car's own (``CarParams``), so a config can only make the car more cautious."""

    max_speed: float = 5.0
    """m/s. Forward limit; the car could do 20 m/s but indoor testing rarely needs > 5."""
    min_speed: float = -2.0
    """m/s (negative: reverse). Reverse is slow on purpose: the lidar barely sees behind."""
    max_steer: float = 0.4189
    """rad, |steering angle| (f1tenth_gym s_max)."""
    max_steer_rate: float = 3.2
    """rad/s, |d steering / dt| (f1tenth_gym sv_max; the servo's real slew rate)."""
    max_accel: float = 9.51
    """m/s^2, |d speed / dt| of commands (f1tenth_gym a_max); emergency stops bypass it."""
    rate_dt_cap_s: float = 0.1
    """s. Rate limits use at most this much elapsed time, so a stalled control loop cannot
    earn a large jump when it resumes."""
    stale_timeout_s: float = 0.1
    """s. Watchdog threshold on the age of the latest scan and odometry (message stamps).
    With a 15 Hz lidar (SICK TIM781: 67 ms between scans) this leaves ~33 ms for transport
    and localisation latency; raise it (e.g. 0.15) if the watchdog fires in normal driving."""
    aeb_enabled: bool = True
    """Automatic emergency braking from the scan's instantaneous time-to-collision."""
    aeb_ttc_s: float = 0.4
    """s. Brake when the smallest iTTC drops below this. At 1-3 m/s a zero-speed command
    takes roughly 0.1-0.3 s to stop the car (a_max 9.51 m/s^2 plus the VESC's and the
    control loop's latency of a few tens of ms), so 0.4 s stops it before contact without
    firing in normal corridor driving (beams beside the car in a 2 m corridor at 1 m/s
    have iTTC >= 2 s)."""
    aeb_min_speed: float = 0.1
    """m/s. Below this speed (measured and commanded) AEB stays quiet, so the car can stand
    or creep next to a wall; at 0.1 m/s it still brakes within 4 cm of contact."""
    lidar_x: float | None = None
    """m ahead of base_link; None takes ``CarParams.lidar_x``. Ranges are measured from the
    lidar; AEB subtracts the part of each beam inside the car's footprint (the bumper is
    ~0.19 m ahead of the lidar) so the TTC is to contact, not to the sensor."""

    def __post_init__(self) -> None:
        if not self.min_speed <= 0.0 <= self.max_speed:
            raise ValueError("safety limits need min_speed <= 0 <= max_speed")
        for name in ("max_steer", "max_steer_rate", "max_accel", "stale_timeout_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"safety.{name} must be > 0")
        if self.aeb_ttc_s < 0.0 or self.aeb_min_speed < 0.0 or self.rate_dt_cap_s <= 0.0:
            raise ValueError("safety.aeb_ttc_s, aeb_min_speed must be >= 0, rate_dt_cap_s > 0")


def beam_exit_distance(
    angles: NDArray[np.float64], lidar_x: float, car: CarParams
) -> NDArray[np.float64]:
    """Distance from the lidar to where each beam leaves the car's footprint rectangle.

    The footprint is ``car.length`` x ``car.width`` centred on the centre of gravity
    (``car.lr`` ahead of base_link); the lidar sits on the centre line at ``lidar_x``.
    """
    front = car.lr + 0.5 * car.length - lidar_x
    rear = car.lr - 0.5 * car.length - lidar_x
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, front / c, np.where(c < 0, rear / c, np.inf))
        ty = np.where(s != 0, car.half_width / np.abs(s), np.inf)
    # A lidar mounted outside the footprint would give negative distances: clip to 0.
    return np.maximum(np.minimum(tx, ty), 0.0)


def min_ttc(
    cos_angles: NDArray[np.float64], ranges_to_contact: NDArray[np.float64], speed: float
) -> float:
    """Smallest instantaneous time-to-collision over the beams for a forward ``speed``.

    Range rate of a static point on a beam at angle a is -speed cos(a); only approaching
    beams (negative range rate) count, so beams behind when moving forward and beams in
    front when reversing are ignored. Returns +inf when nothing approaches.
    """
    cos_angles = np.ascontiguousarray(cos_angles, dtype=np.float64)
    ranges_to_contact = np.ascontiguousarray(ranges_to_contact, dtype=np.float64)
    return float(_min_ttc(cos_angles, ranges_to_contact, float(speed), _TINY_CLOSING))


@nb.njit(cache=True)
def _min_ttc(cos_angles: np.ndarray, ranges: np.ndarray, speed: float, tiny: float) -> float:
    # The numpy expression min(r[a] / c[a]) for a = (c = speed * cos) > tiny, in one pass
    # (twice per control step on 800 beams); NaN propagates as in np.min.
    best = math.inf
    for k in range(cos_angles.shape[0]):
        c = speed * cos_angles[k]
        if c > tiny:
            v = ranges[k] / c
            if math.isnan(v):
                return math.nan
            if v < best:
                best = v
    return best


class SafetyLayer:
    """Clamps, rate limits, a stale-input watchdog and iTTC emergency braking.

    Feed it every scan and odometry (``on_scan``, ``on_odometry``) and pass each command
    through ``filter(cmd, t)``. Not thread-safe: call it from one thread (the control
    loop) or under the caller's lock.
    """

    def __init__(self, config: SafetyConfig | None = None, car: CarParams = F1TENTH) -> None:
        self.config = config if config is not None else SafetyConfig()
        self.car = car
        cfg = self.config
        self.max_speed = min(cfg.max_speed, car.max_speed)
        self.min_speed = max(cfg.min_speed, car.min_speed)
        self.max_steer = min(cfg.max_steer, car.max_steer)
        self.max_steer_rate = min(cfg.max_steer_rate, car.max_steer_rate)
        self.max_accel = min(cfg.max_accel, car.max_accel)
        self.lidar_x = car.lidar_x if cfg.lidar_x is None else cfg.lidar_x
        self.reset()

    def reset(self) -> None:
        """Forget inputs, the previous command and the counters (a new run)."""
        self.interventions: dict[str, int] = dict.fromkeys(KINDS, 0)
        self.episodes: dict[str, int] = dict.fromkeys(KINDS, 0)
        self.last_intervention: str | None = None  # the most severe kind on the last step
        self.last_detail: str = ""  # human-readable reasons of the last step, for logs
        self.last_min_ttc: float = math.inf
        self._active: set[str] = set()
        self._prev: DriveCommand | None = None
        self._scan_stamp: float | None = None
        self._odom: Odometry | None = None
        self._cos: NDArray[np.float64] = np.zeros(0)
        self._to_contact: NDArray[np.float64] = np.zeros(0)

    # -- inputs -----------------------------------------------------------------------
    def on_scan(self, scan: Scan) -> None:
        """Keep the scan's stamp and, per valid beam, cos(angle) and range to contact."""
        self._scan_stamp = scan.stamp
        mask = scan.valid_mask()
        angles = scan.angles()[mask]
        ranges = scan.ranges[mask].astype(np.float64)
        exit_d = beam_exit_distance(angles, self.lidar_x, self.car)
        self._cos = np.cos(angles)
        self._to_contact = np.maximum(ranges - exit_d, 0.0)

    def on_odometry(self, odom: Odometry) -> None:
        self._odom = odom

    # -- the filter ---------------------------------------------------------------------
    def filter(self, cmd: DriveCommand, t: float) -> DriveCommand:
        """The command to send at time ``t``: ``cmd`` made safe (see the module doc)."""
        active: list[str] = []
        reasons: list[str] = []
        prev = self._prev
        prev_speed = prev.speed if prev is not None else self._measured_speed_or_zero()
        prev_steer = prev.steering_angle if prev is not None else 0.0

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
        dt = 0.0 if prev is None else min(max(t - prev.stamp, 0.0), self.config.rate_dt_cap_s)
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
        if broken_speed:
            speed = 0.0  # an immediate stop, like the watchdog's

        # 4. watchdog
        # Stops count only when they change the command (a controller already asking for
        # zero speed was not overridden).
        stale = self._stale_reason(t)
        self.last_min_ttc = math.nan
        if stale is not None:
            if speed != 0.0 and "watchdog" not in active:
                active.append("watchdog")
                reasons.append(stale)
            speed = 0.0
        # 5. AEB (the inputs are fresh here, which it needs)
        elif self.config.aeb_enabled:
            ttc = self._aeb_ttc(speed)
            self.last_min_ttc = ttc
            if ttc < self.config.aeb_ttc_s:
                if speed != 0.0:
                    active.append("aeb")
                    reasons.append(
                        f"AEB: time to collision {ttc:.2f} s < {self.config.aeb_ttc_s} s"
                    )
                speed = 0.0

        self._count(active)
        self.last_detail = "; ".join(reasons)
        out = DriveCommand(
            stamp=t,
            speed=speed,
            steering_angle=steer,
            acceleration=_clip_abs(cmd.acceleration, self.max_accel),
            steering_angle_velocity=_clip_abs(cmd.steering_angle_velocity, self.max_steer_rate),
        )
        self._prev = out
        return out

    def report(self) -> dict[str, dict[str, int]]:
        """``{"steps": {kind: n}, "episodes": {kind: n}}`` for metrics.json."""
        return {"steps": dict(self.interventions), "episodes": dict(self.episodes)}

    # -- internals ----------------------------------------------------------------------
    def _measured_speed_or_zero(self) -> float:
        if self._odom is None or not math.isfinite(self._odom.twist.vx):
            return 0.0
        return float(self._odom.twist.vx)

    def _stale_reason(self, t: float) -> str | None:
        limit = self.config.stale_timeout_s
        if self._scan_stamp is None:
            return "watchdog: no scan received yet"
        if self._odom is None:
            return "watchdog: no odometry received yet"
        if t - self._scan_stamp > limit:
            return f"watchdog: scan is {t - self._scan_stamp:.3f} s old (> {limit} s)"
        if t - self._odom.stamp > limit:
            return f"watchdog: odometry is {t - self._odom.stamp:.3f} s old (> {limit} s)"
        tw = self._odom.twist
        if not (self._odom.pose.is_finite() and math.isfinite(tw.vx) and math.isfinite(tw.omega)):
            return "watchdog: odometry pose or twist is not finite"
        return None

    def _aeb_ttc(self, commanded_speed: float) -> float:
        """Smallest iTTC over the measured and the commanded speed.

        The measured speed catches a car already moving at a wall; the commanded one stops
        a standing car from being driven into a wall it is touching. Speeds below
        ``aeb_min_speed`` are ignored so the car may stand or creep.
        """
        ttc = math.inf
        for v in (self._measured_speed_or_zero(), commanded_speed):
            if abs(v) >= self.config.aeb_min_speed:
                ttc = min(ttc, min_ttc(self._cos, self._to_contact, v))
        return ttc

    def _count(self, active: list[str]) -> None:
        now = set(active)
        for kind in now:
            self.interventions[kind] += 1
            if kind not in self._active:
                self.episodes[kind] += 1
        self._active = now
        self.last_intervention = next((k for k in reversed(KINDS) if k in now), None)


def _clip_abs(value: float, limit: float) -> float:
    if not math.isfinite(value):
        return 0.0
    return min(max(float(value), -limit), limit)
