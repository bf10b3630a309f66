"""From a desired planar velocity to an Ackermann ``DriveCommand``, reversing if it must.

Forward: heading error e -> yaw rate omega = k e -> delta = atan(L omega / v); speed from
|xi'| capped at the nominal speed and reduced with heading error and footprint clearance.

Reverse (corner entrapment; a 90 deg rotation in a 2 m corridor where the turning circle
does not fit): when the attractor lies well off the nose (|e| large) and the forward arc
that would turn the car towards it collides within ``check_distance_m``, the car backs up
with mirrored steering (the same formula with v < 0, so the yaw rate keeps its sign). It
drives forward again once the forward arc is free, the heading error is small, or the
space behind runs out: alternating, this is a multi-point turn.

Escape (a bounded stall): a car held at zero for ``min_mode_time_s`` whose commanded arc
and whose mirrored reverse arc are both blocked (tail swing beside an obstacle, a map
that moved under the car) tries the other arcs: forward and reverse, full left, straight
and full right, each ``escape_distance_m`` long. An arc qualifies if it keeps the stop
clearance, or if it ends with more clearance than the car has now and never dips more
than ``escape_slack_m`` below min(now, stop clearance) on the way (checked on a fine
outline every ``escape_check_step_m``, so the footprint cannot slide over a cell between
two samples); the car creeps along the one that ends with the most clearance, then hands
back to the mapping. Only a car boxed in on every arc stays at rest: the one safe command
left.

Collision checks use ``FreeSpace.clearance`` on circles covering the car footprint along
exact bicycle-model arcs; with ``free=None`` there is no clearance logic and no reversing.
Every command goes through ``CommandLimiter``: steering within +-max_steer and its rate
limit, speed within +-nominal speed (and the car's limits) and its acceleration limit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.controllers.config import AckermannConfig
from sbamp_twin.messages import DriveCommand, FloatArray, FreeSpace, Odometry, Pose2D, wrap_angle
from sbamp_twin.params import F1TENTH, CarParams

_CREEP = 0.3  # speed factor of a car creeping where the clearance alone would stop it


def footprint_circles(car: CarParams, n: int) -> tuple[FloatArray, float]:
    """(n, 2) circle centres in ``base_link`` and their radius, covering the footprint."""
    seg = car.length / n
    x = -car.rear_overhang + seg * (np.arange(n) + 0.5)
    return np.column_stack((x, np.zeros(n))), math.hypot(0.5 * seg, car.half_width)


def arc_poses(pose: Pose2D, steer: float, distance: float, step: float, car: CarParams):
    """(M, 3) poses of the rear axle along a constant-steering arc of signed length."""
    n = max(2, math.ceil(abs(distance) / step) + 1)
    s = np.linspace(0.0, distance, n)
    k = math.tan(steer) / car.wheelbase
    th = pose.theta + k * s
    if abs(k) < 1e-9:
        x = pose.x + s * math.cos(pose.theta)
        y = pose.y + s * math.sin(pose.theta)
    else:
        x = pose.x + (np.sin(th) - math.sin(pose.theta)) / k
        y = pose.y - (np.cos(th) - math.cos(pose.theta)) / k
    return np.column_stack((x, y, th))


@nb.njit(cache=True, nogil=True)
def _footprint_along_arc(x0: float, y0: float, th0: float, k: float, distance: float, n: int,
                         cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
    """(n * m, 2) footprint points (base_link offsets cx, cy) at the n poses of
    ``arc_poses``; pose-major. The arithmetic of ``arc_poses`` (``np.linspace`` included)
    and of the rigid transform, in one compiled call: bit-identical to the numpy version."""
    m = cx.shape[0]
    out = np.empty((n * m, 2))
    step = distance / (n - 1)
    sin0 = math.sin(th0)
    cos0 = math.cos(th0)
    for i in range(n):
        if i == n - 1:
            s = distance
        elif step == 0.0:
            s = i / (n - 1) * distance + 0.0
        else:
            s = i * step + 0.0
        th = th0 + k * s
        if abs(k) < 1e-9:
            x = x0 + s * cos0
            y = y0 + s * sin0
        else:
            x = x0 + (math.sin(th) - sin0) / k
            y = y0 - (math.cos(th) - cos0) / k
        c = math.cos(th)
        sn = math.sin(th)
        for j in range(m):
            out[i * m + j, 0] = x + c * cx[j] - sn * cy[j]
            out[i * m + j, 1] = y + sn * cx[j] + c * cy[j]
    return out


def nan_min(a: float, b: float) -> float:
    """min(a, b) with NaN propagating, as numpy's ``min`` of the two."""
    return a if a <= b or a != a else b


class CommandLimiter:
    """Clamps and rate-limits commands: steering, steering rate, speed, acceleration, and
    (with ``lateral_accel``) the speed to what the commanded curvature allows:
    v^2 tan(delta) / L <= lateral_accel, so no controller asks for more grip than planned."""

    def __init__(self, nominal_speed: float, car: CarParams = F1TENTH,
                 lateral_accel: float | None = None) -> None:
        self.car = car
        self.v_max = min(nominal_speed, car.max_speed)
        self.v_min = max(-nominal_speed, car.min_speed)
        self.lateral_accel = lateral_accel
        self.reset()

    def reset(self) -> None:
        self.speed = 0.0
        self.steer = 0.0

    def apply(self, speed: float, steer: float, t: float, dt: float) -> DriveCommand:
        c = self.car
        dv = c.max_accel * dt
        ds = c.max_steer_rate * dt
        speed = min(max(speed, self.v_min), self.v_max)
        speed = min(max(speed, self.speed - dv), self.speed + dv)
        steer = min(max(steer, -c.max_steer), c.max_steer)
        steer = min(max(steer, self.steer - ds), self.steer + ds)
        if self.lateral_accel is not None and abs(steer) > 1e-6:
            # braking for the curvature is allowed beyond the acceleration limit above
            v_lat = math.sqrt(self.lateral_accel * c.wheelbase / abs(math.tan(steer)))
            speed = min(max(speed, -v_lat), v_lat)
        self.speed, self.steer = speed, steer
        return DriveCommand(stamp=t, speed=speed, steering_angle=steer)


class AckermannMapper:
    """Maps a desired map-frame velocity to a limited ``DriveCommand`` (with reverse)."""

    def __init__(self, config: AckermannConfig = AckermannConfig(), car: CarParams = F1TENTH,
                 lateral_accel: float | None = None):
        self.config = config
        self.car = car
        self.limiter = CommandLimiter(config.nominal_speed, car, lateral_accel)
        if config.footprint_mode == "outline":
            # Circles along the axis stick out ~0.1 m past the bumpers and would make a car
            # parked nose-to-wall look stuck in every direction; the outline is exact.
            self._circles, self._radius = car.footprint_outline(config.outline_spacing_m), 0.0
        else:
            self._circles, self._radius = footprint_circles(car, config.footprint_circles)
        self._reach = float(np.linalg.norm(self._circles, axis=1).max()) + self._radius
        self._cx = np.ascontiguousarray(self._circles[:, 0], dtype=np.float64)
        self._cy = np.ascontiguousarray(self._circles[:, 1], dtype=np.float64)
        # Escapes start where the clearance is near zero: the outline and the poses are
        # sampled finely enough that no cell can slip between them unseen.
        dense = car.footprint_outline(config.escape_check_step_m)
        self._dense_x = np.ascontiguousarray(dense[:, 0], dtype=np.float64)
        self._dense_y = np.ascontiguousarray(dense[:, 1], dtype=np.float64)
        self.reset()

    def reset(self) -> None:
        self.limiter.reset()
        self.reversing = False
        self._mode_since = -math.inf
        self._settle_until = -math.inf
        self._stalled_since: float | None = None  # forward, held at zero by clearance
        # An escape manoeuvre: direction (+-1), steering, clearance floor, start point.
        self._escape: tuple[float, float, float, FloatArray] | None = None
        self.escapes = 0  # escape manoeuvres started (a counter for metrics and tests)
        self._turn_sign = 1.0
        self._axle_key: tuple[FreeSpace, Pose2D] | None = None
        self._axle_clearance = math.nan

    # -- collision checks ------------------------------------------------------------
    def _arc_clearances(self, pose: Pose2D, steer: float, distance: float,
                        free: FreeSpace, dense: bool = False) -> FloatArray:
        """Footprint clearance (m) at each pose along an arc, the start pose first
        (``dense``: the escape checks' fine outline and pose spacing)."""
        pts, n = self._arc_points(pose, steer, distance, dense)
        d = free.clearance(pts).reshape(n, -1)
        return d.min(axis=1) - (0.0 if dense else self._radius)

    def _arc_points(self, pose: Pose2D, steer: float, distance: float,
                    dense: bool) -> tuple[FloatArray, int]:
        """The footprint points at the poses along the arc (pose-major) and the pose count."""
        step = self.config.escape_check_step_m if dense else self.config.check_step_m
        n = max(2, math.ceil(abs(distance) / step) + 1)
        k = math.tan(steer) / self.car.wheelbase
        cx, cy = (self._dense_x, self._dense_y) if dense else (self._cx, self._cy)
        return _footprint_along_arc(pose.x, pose.y, pose.theta, k, float(distance), n, cx,
                                    cy), n

    def _arc_summary(self, pose: Pose2D, steer: float, distance: float, free: FreeSpace,
                     dense: bool = False) -> tuple[float, float, float]:
        """Of ``_arc_clearances``: the first, the smallest after the first, and the last.

        A map that answers ``clearance_min`` (``CollisionMap``) gives the three minima in one
        compiled call that searches less (bit-identical: see its doc); any other
        ``FreeSpace`` is asked for every point."""
        clearance_min = getattr(free, "clearance_min", None)
        if clearance_min is None:
            clr = self._arc_clearances(pose, steer, distance, free, dense)
            return float(clr[0]), float(clr[1:].min()), float(clr[-1])
        pts, n = self._arc_points(pose, steer, distance, dense)
        m = pts.shape[0] // n
        first, middle, last = clearance_min(pts, np.array((m, (n - 1) * m, n * m)))
        r = 0.0 if dense else self._radius
        # min(x - r) = min(x) - r: subtracting a constant keeps the order of floats
        return float(first - r), float(nan_min(middle, last) - r), float(last - r)

    def _arc_clearance(self, pose: Pose2D, steer: float, distance: float,
                       free: FreeSpace) -> tuple[float, bool]:
        """Smallest clearance along the arc after the start, and whether the arc moves the
        footprint away from obstacles (never closer than where it starts)."""
        # Far from everything (most of the time on open track) one query of the rear axle
        # bounds the whole arc from below: every footprint point stays within
        # reach + |distance| of it. Above the slow-down band that bound decides nothing,
        # so the detailed check is skipped.
        if self._axle_key is None or self._axle_key[0] is not free or self._axle_key[1] is not pose:
            # Up to five arcs are checked from one pose per step: measure the axle once.
            clearance_at = getattr(free, "clearance_at", None)
            if clearance_at is not None:
                self._axle_clearance = float(clearance_at(pose.x, pose.y))
            else:
                self._axle_clearance = float(free.clearance(pose.xy[None, :])[0])
            self._axle_key = (free, pose)
        bound = self._axle_clearance - self._reach - abs(distance)
        if bound > self.config.slow_clearance_m:
            return bound, False
        first, ahead, _ = self._arc_summary(pose, steer, distance, free)
        return ahead, ahead >= first - 1e-9

    def _arc_free(self, pose: Pose2D, steer: float, distance: float, free: FreeSpace) -> bool:
        """An arc is drivable if it keeps the stop clearance, or if it only moves away from
        what is already too close (so a car parked against a wall can always back out)."""
        ahead, escaping = self._arc_clearance(pose, steer, distance, free)
        return ahead > self.config.stop_clearance_m or escaping

    # -- the mapping -----------------------------------------------------------------
    def command(
        self,
        desired_velocity: FloatArray | tuple[float, float],
        odom: Odometry,
        free: FreeSpace | None,
        t: float,
        dt: float,
    ) -> tuple[DriveCommand, bool]:
        """One limited command and whether the car is reversing."""
        cfg, car = self.config, self.car
        pose = odom.pose
        self._axle_key = None  # the axle clearance is reused within this step only
        vx, vy = float(desired_velocity[0]), float(desired_velocity[1])
        vmag = math.hypot(vx, vy)
        if vmag < 1e-6:
            return self.limiter.apply(0.0, self.limiter.steer, t, dt), self.reversing
        e = wrap_angle(math.atan2(vy, vx) - pose.theta)
        # Keep the turn direction when the target is nearly straight behind: the sign of e
        # flips there and would make the car dither between left and right.
        if abs(e) < 2.6 or not self.reversing:
            self._turn_sign = 1.0 if e >= 0 else -1.0
        turn = self._turn_sign
        if abs(e) >= 2.6:
            e = turn * abs(e)
        omega = cfg.heading_gain * e
        speed_fwd = min(vmag, cfg.nominal_speed) * max(cfg.min_heading_factor, math.cos(e))

        if free is not None:
            self._update_mode(pose, e, turn, free, t)
        else:
            self.reversing, self._escape = False, None

        if self.reversing:
            speed = -min(cfg.reverse_speed, cfg.nominal_speed)
        else:
            speed = speed_fwd
        v_steer = math.copysign(max(abs(speed), cfg.min_steer_speed), speed)
        steer = math.atan(car.wheelbase * omega / v_steer)  # v < 0 mirrors the steering
        if self._escape is not None:
            direction, steer = self._escape[0], self._escape[1]
            speed = direction * min(cfg.reverse_speed, cfg.nominal_speed) * _CREEP
        if t < self._settle_until:
            return self.limiter.apply(0.0, steer, t, dt), self.reversing
        if free is not None and self._escape is None:
            # Slow down with the clearance along the short arc about to be driven.
            # The horizon grows with the speed already commanded, so a stopped car may
            # still creep up to the wall while a fast one brakes early.
            v_now = abs(self.limiter.speed)
            dist = math.copysign(max(cfg.immediate_distance_m, v_now * cfg.slow_horizon_s), speed)
            clr, escaping = self._arc_clearance(pose, steer, dist, free)
            span = cfg.slow_clearance_m - cfg.stop_clearance_m
            factor = min(1.0, max(0.0, (clr - cfg.stop_clearance_m) / span))
            # Creep rather than stall while there is still room to move, or while the
            # motion only takes the car away from what is too close.
            speed *= max(factor, _CREEP if clr > cfg.stop_clearance_m or escaping else 0.0)
            if speed == 0.0 and not self.reversing:
                if self._stalled_since is None:
                    self._stalled_since = t
            else:
                self._stalled_since = None
        return self.limiter.apply(speed, steer, t, dt), self.reversing

    def _update_mode(self, pose: Pose2D, e: float, turn: float, free: FreeSpace, t: float):
        cfg, car = self.config, self.car
        full = turn * car.max_steer
        dwell_ok = t - self._mode_since >= cfg.min_mode_time_s
        if self._escape is not None:
            if t >= self._settle_until and not self._escape_goes_on(pose, free):
                direction = self._escape[0]
                self._escape = None  # done (or blocked): the mapping decides again
                self.reversing = False
                if direction < 0:
                    self._switch(t, full)  # forward again: wait for the steering
                else:
                    self._stalled_since, self._mode_since = None, t
            return
        if not self.reversing:
            # Stalled: the arc actually commanded (its steering is sharper than the
            # gentle one checked below when the speed is low) keeps the car at zero.
            # Without this the two checks disagreed and the car stood still for seconds.
            stalled = (self._stalled_since is not None
                       and t - self._stalled_since >= cfg.min_mode_time_s)
            if not stalled and abs(e) < cfg.reverse_heading_rad and self._arc_free(
                pose, self._steer_for(e, 1.0), cfg.immediate_distance_m, free
            ):
                return
            fwd_ok = self._arc_free(pose, full, cfg.check_distance_m, free)
            fwd_now = self._arc_free(pose, full, cfg.immediate_distance_m, free)
            back_now = self._arc_free(pose, -full, -cfg.immediate_distance_m, free)
            if back_now and (not fwd_now or stalled or (not fwd_ok and dwell_ok)):
                self.reversing = True
                self._switch(t, -full)
            elif stalled:
                self._start_escape(pose, free, t)
        else:
            back_now = self._arc_free(pose, -full, -cfg.immediate_distance_m, free)
            fwd_ok = self._arc_free(pose, full, cfg.check_distance_m, free)
            done = abs(e) < cfg.forward_heading_rad or fwd_ok
            if not back_now or (done and dwell_ok):
                self.reversing = False
                self._switch(t, full)

    def _start_escape(self, pose: Pose2D, free: FreeSpace, t: float) -> None:
        """Deadlock: neither the commanded arc nor the mirrored reverse one is drivable.
        Take the arc (forward or reverse; full left, straight, full right) that qualifies
        as an escape and ends with the most clearance; none qualifies: stay at rest."""
        cfg, full = self.config, self.car.max_steer
        best: tuple[float, float, float, float] | None = None
        for direction in (1.0, -1.0):
            for steer in (full, 0.0, -full):
                now, low, end = self._arc_summary(pose, steer, direction * cfg.escape_distance_m,
                                                  free, dense=True)
                floor = max(min(now, cfg.stop_clearance_m) - cfg.escape_slack_m, 0.0)
                if not (low > cfg.stop_clearance_m or (end > now and low >= floor)):
                    continue
                if best is None or end > best[0] + 1e-9:
                    best = (end, direction, steer, floor)
        if best is None:
            self._stalled_since = t  # boxed in: look again after another dwell
            return
        self._escape = (best[1], best[2], best[3], pose.xy.copy())
        self.reversing = best[1] < 0
        self.escapes += 1
        self._switch(t, best[2])

    def _escape_goes_on(self, pose: Pose2D, free: FreeSpace) -> bool:
        """Whether the escape still has way to go and the rest of its arc keeps the floor
        it started with (a fixed floor: the car can never ratchet closer step by step)."""
        assert self._escape is not None
        direction, steer, floor, start = self._escape
        left = self.config.escape_distance_m - float(np.hypot(*(pose.xy - start)))
        if left <= 0.0:
            return False
        dist = direction * max(left, self.config.check_step_m)
        first, rest, _ = self._arc_summary(pose, steer, dist, free, dense=True)
        return bool(nan_min(first, rest) >= floor)

    def _switch(self, t: float, steer: float) -> None:
        """A forward/reverse switch at ``t`` towards ``steer``: wait for the steering."""
        self._stalled_since = None
        swing = abs(steer - self.limiter.steer) / self.car.max_steer_rate
        self._settle_until = t + swing + self.config.steer_settle_s
        self._mode_since = self._settle_until  # the dwell counts motion, not waiting

    def _steer_for(self, e: float, direction: float) -> float:
        cfg = self.config
        v = direction * max(cfg.nominal_speed, cfg.min_steer_speed)
        steer = math.atan(self.car.wheelbase * cfg.heading_gain * e / v)
        return min(max(steer, -self.car.max_steer), self.car.max_steer)
