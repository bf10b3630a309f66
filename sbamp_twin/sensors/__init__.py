"""Simulated sensors: a planar lidar and odometry, reading the MuJoCo world."""

from sbamp_twin.sensors.lidar import Lidar, LidarConfig
from sbamp_twin.sensors.odometry import OdometryConfig, OdometrySensor

__all__ = ["Lidar", "LidarConfig", "OdometryConfig", "OdometrySensor"]
