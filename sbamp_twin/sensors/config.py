"""Typed configs of the simulated sensors (lidar, odometry), loadable without MuJoCo."""

from __future__ import annotations

import math
import typing
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from sbamp_twin.config_model import ConfigModel

LidarMode = Literal["auto", "exact", "hybrid"]
MODES: tuple[str, ...] = typing.get_args(LidarMode)


class LidarConfig(ConfigModel):
    """Beam layout, rate, range and noise. Defaults: SICK TIM781 (270 deg, 0.333 deg,
    15 Hz, 0.05-25 m)."""

    num_beams: int = Field(812, ge=2, le=100_000)
    """Beams per sweep (270 deg / 0.333 deg + 1)."""
    fov: float = Field(math.radians(270.0), gt=0.0, le=2.0 * math.pi)
    """rad, first to last beam, centred on +x."""
    rate_hz: float = Field(15.0, ge=1.0, le=1000.0)
    """Hz, sweeps per second."""
    range_min: float = Field(0.05, ge=0.0, le=1000.0)
    """m; closer returns read -inf."""
    range_max: float = Field(25.0, gt=0.0, le=1000.0)
    """m; no return within this reads +inf."""
    noise_std: float = Field(0.02, ge=0.0, le=10.0)
    """m, Gaussian range noise (0 for exact tests)."""
    frame_id: str = "laser"
    mode: LidarMode = "auto"
    """"exact" (mj_multiRay), "hybrid" (distance field + obstacles) or "auto"."""
    hybrid_above_walls: int = Field(64, ge=0)
    """auto: hybrid when the track has more static wall geoms than this."""
    hybrid_lattice_above_walls: int = Field(16, ge=0)
    """auto: hybrid also when the track has more static wall geoms than this and they all
    lie on one lattice (an imported map: the wall field is then exact, and faster than the
    exact cast from a few dozen geoms on; the project's small tracks stay below it)."""
    field_resolution: float | None = Field(None, gt=0.0, le=1.0)
    """m, grid pitch of the hybrid's wall field; None = the walls' own lattice (exact on
    imported maps), else 0.05 m."""

    @model_validator(mode="after")
    def _range_order(self) -> LidarConfig:
        if not self.range_min < self.range_max:
            raise ValueError(f"lidar needs range_min < range_max, got {self.range_min}, "
                             f"{self.range_max}")
        return self

    @property
    def angle_min(self) -> float:
        return -0.5 * self.fov

    @property
    def angle_increment(self) -> float:
        return self.fov / (self.num_beams - 1)

    @property
    def period(self) -> float:
        """Seconds between sweeps."""
        return 1.0 / self.rate_hz

    def angles(self) -> NDArray[np.float64]:
        return self.angle_min + self.angle_increment * np.arange(self.num_beams,
                                                                 dtype=np.float64)


class OdometryConfig(ConfigModel):
    """Rate, noise and drift of the odometry source."""

    rate_hz: float = Field(100.0, ge=1.0, le=1000.0)
    """Hz, measurements per second (the scenario's ``rates.odometry_hz``)."""
    position_noise_std: float = Field(0.0, ge=0.0, le=100.0)
    """m, white noise on x and y."""
    yaw_noise_std: float = Field(0.0, ge=0.0, le=10.0)
    """rad, white noise on the heading."""
    speed_noise_std: float = Field(0.0, ge=0.0, le=100.0)
    """m/s, white noise on vx and vy."""
    yaw_rate_noise_std: float = Field(0.0, ge=0.0, le=100.0)
    """rad/s, white noise on the yaw rate."""
    drift_rate: float = Field(0.0, ge=0.0, le=100.0)
    """m/sqrt(s), random-walk drift of the position offset."""
    yaw_drift_rate: float = Field(0.0, ge=0.0, le=10.0)
    """rad/sqrt(s), random-walk drift of the heading offset."""
    frame_id: str = "map"
    child_frame_id: str = "base_link"

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def noisy(self) -> bool:
        return any(s > 0.0 for s in (self.position_noise_std, self.yaw_noise_std,
                                     self.speed_noise_std, self.yaw_rate_noise_std,
                                     self.drift_rate, self.yaw_drift_rate))
