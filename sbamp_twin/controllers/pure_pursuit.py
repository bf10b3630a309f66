"""The paper's "RRT*" arm: pure pursuit along the latest RRT* path.

It tracks the latest *valid* path only: before the first solved plan, after a failed
plan, or once the car has run past the end of its path it has no reference, so it stops
(speed 0, ``valid_reference=False``). Commands pass the same ``CommandLimiter`` as SBAMP's
(steering, steering rate, speed and acceleration limits). It never reverses.

Speed: the plan's speed profile (``planning/speed_profile.py``, the car's g-g limits over
the path's curvature, braking to the path's end) at the car's position, the same profile
SBAMP follows. The lookahead distance grows with speed (``lookahead_time_s``), as pure
pursuit needs to stay stable at racing speed; at the paper's 1 m/s it is ``lookahead_m``.
"""

from __future__ import annotations

import math

import numpy as np

from sbamp_twin.controllers.ackermann import CommandLimiter
from sbamp_twin.controllers.config import PurePursuitConfig
from sbamp_twin.controllers.path_kernels import as_path, interp_one, nearest_on_path, point_at_arc
from sbamp_twin.messages import (
    Arm,
    ControllerState,
    DriveCommand,
    FloatArray,
    FreeSpace,
    Odometry,
    PlanResult,
)
from sbamp_twin.params import F1TENTH, CarParams
from sbamp_twin.planning.config import SpeedProfileConfig
from sbamp_twin.planning.speed_profile import PathSpeedProfile, plan_limits


class PurePursuitController:
    """Pure pursuit on the latest valid RRT* path; stops without one."""

    arm: Arm = "rrt_pure_pursuit"

    def __init__(self, config: PurePursuitConfig = PurePursuitConfig(), car: CarParams = F1TENTH,
                 *, speed_profile: SpeedProfileConfig | None = None):
        self.config = config
        self.car = car
        self.speed_profile = speed_profile or SpeedProfileConfig()
        v_cap = min(config.nominal_speed, car.max_speed)
        self._limits = plan_limits(self.speed_profile, car, v_cap)
        self.limiter = CommandLimiter(config.nominal_speed, car, self._limits.lateral)
        self.reset()

    def reset(self) -> None:
        self.limiter.reset()
        self._path: FloatArray | None = None
        self._cum: FloatArray | None = None
        self._speeds: PathSpeedProfile | None = None
        self._last_t: float | None = None

    def prepare_plan(
        self, result: PlanResult
    ) -> tuple[FloatArray, FloatArray, PathSpeedProfile] | None:
        """The path, its arc lengths and speed profile (None for a failed plan)."""
        if result.path is None or len(result.path) < 2:
            return None
        P = as_path(result.path.points)
        cum = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))))
        return P, cum, PathSpeedProfile(P, self._limits, self.speed_profile.spacing_m)

    def adopt_plan(self, prepared: tuple[FloatArray, FloatArray, PathSpeedProfile] | None,
                   free: FreeSpace | None) -> None:
        """Adopt a solved path; a failed plan leaves the car without a reference."""
        if prepared is None:
            self._path = None
            return
        self._path, self._cum, self._speeds = prepared

    def on_plan(self, result: PlanResult, free: FreeSpace | None) -> None:
        """Adopt a solved path; a failed plan leaves the car without a reference."""
        self.adopt_plan(self.prepare_plan(result), free)

    def _point_at(self, s: float) -> FloatArray:
        assert self._path is not None and self._cum is not None
        return np.array(point_at_arc(s, self._path, self._cum))

    def _project(self, x: FloatArray) -> tuple[float, float]:
        """Arc length of the nearest path point and whether the car is past the end."""
        assert self._path is not None and self._cum is not None
        return nearest_on_path(float(x[0]), float(x[1]), self._path, self._cum)

    def compute(
        self, odom: Odometry, free: FreeSpace | None, t: float
    ) -> tuple[DriveCommand, ControllerState]:
        cfg = self.config
        dt_c = 1.0 / cfg.control_rate_hz
        dt = dt_c if self._last_t is None else min(max(t - self._last_t, 0.0), 0.1) or dt_c
        self._last_t = t
        pose = odom.pose
        x = pose.xy
        px, py = float(x[0]), float(x[1])
        if self._path is not None:
            assert self._cum is not None
            s, past = nearest_on_path(px, py, self._path, self._cum)
            to_end = float(np.linalg.norm(self._path[-1] - x))
            if past or to_end < cfg.goal_reached_m:
                self._path = None  # used up: nothing left to pursue
        if self._path is None:
            cmd = self.limiter.apply(0.0, self.limiter.steer, t, dt)
            return cmd, ControllerState(stamp=t, arm=self.arm, valid_reference=False)
        v_now = abs(self.limiter.speed)
        assert self._cum is not None
        tx, ty = point_at_arc(s + max(cfg.lookahead_m, cfg.lookahead_time_s * v_now),
                              self._path, self._cum)
        th = pose.theta
        dx, dy = tx - px, ty - py
        # Target in base_link: lateral offset y_l and distance ld -> curvature 2 y_l / ld^2.
        y_l = -math.sin(th) * dx + math.cos(th) * dy
        ld2 = max(dx * dx + dy * dy, 1e-6)
        steer = math.atan(2.0 * self.car.wheelbase * y_l / ld2)
        assert self._speeds is not None
        speed = min(cfg.nominal_speed, interp_one(s, self._speeds.s, self._speeds.v))
        if cfg.slow_down_gain is not None:
            speed = min(speed, cfg.slow_down_gain * to_end)
        cmd = self.limiter.apply(speed, steer, t, dt)
        state = ControllerState(
            stamp=t,
            arm=self.arm,
            valid_reference=True,
            desired_velocity=np.array((math.cos(th) * cmd.speed, math.sin(th) * cmd.speed)),
            attractor=np.array((tx, ty)),
            segment=np.array(((px, py), (tx, ty))),
            lyapunov=math.nan,  # no Lyapunov function: pure pursuit has no certificate
        )
        return cmd, state
