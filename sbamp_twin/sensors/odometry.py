"""Odometry of the simulated car: the true pose and twist with optional noise and drift.

Noise is white per measurement. Drift is a random walk of a map-frame offset (x, y, yaw)
whose standard deviation grows as ``rate * sqrt(elapsed time)``, so a long run wanders off
slowly the way wheel odometry or a particle filter without a map does. Everything is off
by default (perfect odometry, as from the particle filter on a good map).
"""

from __future__ import annotations

import math

import numpy as np

from sbamp_twin.messages import Odometry, Pose2D, Twist2D, wrap_angle
from sbamp_twin.sensors.config import OdometryConfig
from sbamp_twin.sim.world import World


class OdometrySensor:
    """Measures ``base_link`` in ``map`` from the world's truth."""

    def __init__(
        self, world: World, config: OdometryConfig | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.world = world
        self.config = config or OdometryConfig()
        if self.config.noisy and rng is None:
            raise ValueError("noisy odometry needs an explicit np.random.Generator (rng)")
        self.rng = rng
        self._drift = np.zeros(3)  # x, y, yaw offset
        self._last_stamp: float | None = None

    @property
    def period(self) -> float:
        return self.config.period

    @property
    def drift(self) -> Pose2D:
        """The current drift offset (x, y, yaw) added to the true pose."""
        return Pose2D(float(self._drift[0]), float(self._drift[1]), float(self._drift[2]))

    def measure(self, stamp: float, pose: Pose2D | None = None,
                twist: Twist2D | None = None) -> Odometry:
        """Odometry at ``stamp``; ``pose`` and ``twist`` are the world's true ones now, if
        the caller has already read them (the tick loop does: one read per tick)."""
        cfg = self.config
        if pose is None:
            pose = self.world.pose()
        if twist is None:
            twist = self.world.twist()
        if not cfg.noisy:
            return Odometry(stamp, pose, twist, cfg.frame_id, cfg.child_frame_id)
        assert self.rng is not None
        rng = self.rng
        dt = 0.0 if self._last_stamp is None else max(0.0, stamp - self._last_stamp)
        self._last_stamp = stamp
        # One fixed-size draw per measurement keeps the random stream independent of dt.
        z = rng.standard_normal(9)
        sq = math.sqrt(dt)
        self._drift += (cfg.drift_rate * sq * z[0], cfg.drift_rate * sq * z[1],
                        cfg.yaw_drift_rate * sq * z[2])
        noisy_pose = Pose2D(
            pose.x + self._drift[0] + cfg.position_noise_std * z[3],
            pose.y + self._drift[1] + cfg.position_noise_std * z[4],
            wrap_angle(pose.theta + self._drift[2] + cfg.yaw_noise_std * z[5]),
        )
        noisy_twist = Twist2D(
            twist.vx + cfg.speed_noise_std * z[6],
            twist.vy + cfg.speed_noise_std * z[7],
            twist.omega + cfg.yaw_rate_noise_std * z[8],
        )
        return Odometry(stamp, noisy_pose, noisy_twist, cfg.frame_id, cfg.child_frame_id)
