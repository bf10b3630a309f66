"""Friction- and acceleration-limited speeds along a path (pure functions).

The car's g-g limits (peak lateral acceleration, drive and brake acceleration, from the
car profile through ``CarParams``) bound the speed at every point of a path:

1. curvature: the planner's shortcut path is a polyline, so each vertex is rounded by the
   fillet a car would drive (the circle tangent to both segments, tangent length half the
   shorter segment); its curvature holds over the fillet's arc;
2. cornering: v^2 |kappa| <= a_lat;
3. forward pass: from the start speed, v_{i+1}^2 <= v_i^2 + 2 ds a_x(v_i, kappa_i), the
   drive acceleration left inside the friction ellipse
   a_x = a_drive sqrt(1 - (v^2 kappa / a_lat)^2);
4. backward pass: the same with the brake limit towards the end speed.

The result is the classic minimum-time profile on a fixed line. ``stopping_distance`` and
``planning_horizon`` say how far ahead a plan must reach for braking to the end of it never
to bind in steady state (the plan is renewed long before the car gets there).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from sbamp_twin.messages import FloatArray
from sbamp_twin.params import CarParams
from sbamp_twin.planning.config import SpeedProfileConfig
from sbamp_twin.planning.polyline_kernels import project_on


@dataclass(frozen=True)
class GGLimits:
    """The accelerations a profile may use (m/s^2), and its speed cap (m/s)."""

    lateral: float
    accel: float
    brake: float
    v_max: float

    def __post_init__(self) -> None:
        if not (self.lateral > 0 and self.accel > 0 and self.brake > 0 and self.v_max >= 0):
            raise ValueError(f"GGLimits need positive accelerations and v_max >= 0, got {self}")


def plan_limits(config: SpeedProfileConfig, car: CarParams, v_max: float) -> GGLimits:
    """The accelerations plans use on ``car`` (its g-g limits times the config's shares),
    capped at ``v_max``."""
    return GGLimits(lateral=config.lateral_fraction * car.max_lateral_accel,
                    accel=config.accel_fraction * car.max_accel,
                    brake=config.brake_fraction * car.max_decel,
                    v_max=v_max)


def plan_horizon(config: SpeedProfileConfig, car: CarParams, v: float) -> float:
    """m a plan must reach ahead at speed ``v`` (``planning_horizon`` at the planned braking)."""
    return planning_horizon(v, config.brake_fraction * car.max_decel, config.reaction_s,
                            config.horizon_margin_m)


def fillet_curvature(points: FloatArray, spacing: float) -> tuple[FloatArray, FloatArray]:
    """Resample ``points`` (N, 2) every ~``spacing`` m; returns arc lengths (M,) and the
    unsigned curvature (M,) of the filleted path at them."""
    pts = np.asarray(points, dtype=np.float64)
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = np.concatenate(([True], seg_len > 1e-9))
    pts = pts[keep]
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate(([0.0], np.cumsum(seg_len)))
    total = float(cum[-1])
    n = max(2, math.ceil(total / spacing) + 1)
    s = np.linspace(0.0, total, n)
    kappa = np.zeros(n)
    for i in range(1, len(pts) - 1):
        a, b = seg_len[i - 1], seg_len[i]
        h0 = math.atan2(seg[i - 1, 1], seg[i - 1, 0])
        h1 = math.atan2(seg[i, 1], seg[i, 0])
        phi = abs((h1 - h0 + math.pi) % (2.0 * math.pi) - math.pi)  # turning angle
        if phi < 1e-9:
            continue
        tangent = 0.5 * min(a, b)
        k = math.tan(0.5 * min(phi, math.pi - 1e-6)) / tangent
        on = np.abs(s - cum[i]) <= tangent + 0.5 * spacing  # the fillet's arc, at least 1 point
        kappa[on] = np.maximum(kappa[on], k)
    return s, kappa


def profile_speeds(s: FloatArray, kappa: FloatArray, limits: GGLimits, *,
                   v_start: float, v_end: float | None = 0.0) -> FloatArray:
    """Speeds (M,) at arc lengths ``s`` (increasing) of a line with curvature ``kappa``.

    ``v_start`` is the car's speed at s[0] (clipped to what the line allows there);
    ``v_end`` the speed to reach by s[-1] (None: free).
    """
    s = np.asarray(s, dtype=np.float64)
    k = np.abs(np.asarray(kappa, dtype=np.float64))
    lim = limits
    with np.errstate(divide="ignore"):
        v_corner = np.where(k > 1e-12, np.sqrt(lim.lateral / np.maximum(k, 1e-12)), np.inf)
    v = np.minimum(v_corner, lim.v_max)
    ds = np.diff(s)
    v[0] = min(v[0], max(v_start, 0.0))
    for i in range(len(s) - 1):  # forward: drive acceleration inside the ellipse
        v[i + 1] = min(v[i + 1], math.sqrt(v[i] ** 2 + 2.0 * ds[i] * _a_x(v[i], k[i], lim,
                                                                           lim.accel)))
    if v_end is not None:
        v[-1] = min(v[-1], max(v_end, 0.0))
    for i in range(len(s) - 2, -1, -1):  # backward: braking inside the ellipse
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * ds[i] * _a_x(v[i + 1], k[i + 1], lim,
                                                                       lim.brake)))
    return v


def _a_x(v: float, k: float, lim: GGLimits, a_max: float) -> float:
    """Longitudinal acceleration left inside the friction ellipse at speed v, curvature k."""
    # 1 - used^2 as (1 - used)(1 + used), 1 - used = (lateral - v^2 k) / lateral. The reserve
    # has an infinite slope at the corner speed, where v = sqrt(lateral / k) rounds to a spare
    # of +-1 ulp and sqrt(ulp) ~ 1.5e-8 would be read as grip: a few ulps are exactly zero.
    spare = (lim.lateral - v * v * k) / lim.lateral
    if spare <= 8.0 * sys.float_info.epsilon:
        return 0.0
    return a_max * math.sqrt(spare * (2.0 - spare))


def path_profile(points: FloatArray, limits: GGLimits, *, v_start: float,
                 v_end: float | None = 0.0, spacing: float = 0.1
                 ) -> tuple[FloatArray, FloatArray]:
    """Arc lengths and profile speeds along a polyline path (fillets at its vertices)."""
    s, kappa = fillet_curvature(points, spacing)
    return s, profile_speeds(s, kappa, limits, v_start=v_start, v_end=v_end)


def closed_line_profile(points: FloatArray, limits: GGLimits
                        ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Minimum-time speeds around a closed, finely sampled line (a track's centerline).

    Curvature at each point from the heading change over the half segments beside it; the
    passes run over three laps so the start of the lap sees the braking and accelerating
    of its end. Returns (s, kappa, v) at the points, for one lap.
    """
    pts = np.asarray(points, dtype=np.float64)
    seg = np.roll(pts, -1, axis=0) - pts  # segment i: point i -> point i + 1 (wrapping)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    head = np.arctan2(seg[:, 1], seg[:, 0])
    turn = (head - np.roll(head, 1) + math.pi) % (2.0 * math.pi) - math.pi  # at point i
    kappa = np.abs(turn) / np.maximum(0.5 * (seg_len + np.roll(seg_len, 1)), 1e-9)
    s = np.concatenate(([0.0], np.cumsum(seg_len)[:-1]))
    total = float(np.sum(seg_len))
    n = len(s)
    s3 = np.concatenate((s, s + total, s + 2.0 * total))
    v3 = profile_speeds(s3, np.tile(kappa, 3), limits, v_start=limits.v_max, v_end=None)
    return s, kappa, v3[n:2 * n]


def lap_time(s: FloatArray, v: FloatArray, total: float) -> float:
    """Time (s) to drive a closed line of length ``total`` at speeds v(s) (trapezoids in 1/v)."""
    s_loop = np.concatenate((s, [total]))
    v_loop = np.concatenate((v, v[:1]))
    ds = np.diff(s_loop)
    return float(np.sum(2.0 * ds / np.maximum(v_loop[:-1] + v_loop[1:], 1e-9)))


def speed_at(s_query: float, s: FloatArray, v: FloatArray) -> float:
    """Profile speed at arc length ``s_query`` (linear in between, clamped at the ends)."""
    return float(np.interp(s_query, s, v))


def stopping_distance(v: float, brake: float) -> float:
    """m to stop from ``v`` at a constant ``brake`` deceleration."""
    return v * v / (2.0 * brake)


def planning_horizon(v: float, brake: float, reaction_s: float, margin_m: float) -> float:
    """How far ahead a plan must reach at speed ``v``: the stopping distance, the distance
    driven before a newer plan (and the brakes) take over, and a margin."""
    return stopping_distance(v, brake) + v * reaction_s + margin_m


class PathSpeedProfile:
    """The profile along one plan's path, queried at the car's position.

    The car may start at any speed (the command limiter ramps it); the path's end is a
    stop: the plan reaches ``planning_horizon`` ahead, so that braking only binds if the
    plan really ends there (the end of an open track, or no way on).
    """

    def __init__(self, points: FloatArray, limits: GGLimits, spacing: float = 0.1) -> None:
        self.points = np.asarray(points, dtype=np.float64)
        seg = np.diff(self.points, axis=0)
        self._a = np.ascontiguousarray(self.points[:-1])
        self._seg = seg
        self._cum = np.concatenate(([0.0], np.cumsum(np.sqrt((seg * seg).sum(1)))))
        self._all = np.arange(seg.shape[0])
        self.s, self.v = path_profile(self.points, limits, v_start=limits.v_max, v_end=0.0,
                                      spacing=spacing)

    def arc_length(self, xy: FloatArray) -> float:
        """Arc length of the path point nearest to ``xy`` (the first of equally near ones).

        Called at every control step, twice while SBAMP blends two fields: compiled
        (``polyline_kernels.project_on``), ~200 us of numpy call overhead otherwise."""
        return float(project_on(float(xy[0]), float(xy[1]), self._a, self._seg, self._cum,
                                self._all)[0])

    def speed_at(self, xy: FloatArray) -> float:
        """Profile speed (m/s) at the path point nearest to ``xy``."""
        return speed_at(self.arc_length(xy), self.s, self.v)
