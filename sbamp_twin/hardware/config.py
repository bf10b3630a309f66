"""The scenario's ``hardware:`` section, loadable without ROS."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from sbamp_twin.config_model import ConfigModel


class HardwareConfig(ConfigModel):
    """How the node meets the car's ROS graph."""

    scan_topic: str = Field("/scan", min_length=1)
    """sensor_msgs/LaserScan from the lidar driver (sensor-data QoS)."""
    odom_topic: str = Field("/odom", min_length=1)
    """nav_msgs/Odometry of base_link in map; "/pf/pose/odom" for the particle filter."""
    drive_topic: str = Field("/drive", min_length=1)
    """ackermann_msgs/AckermannDriveStamped out: ackermann_mux's navigation input."""
    drive_frame_id: str = "base_link"
    """header.frame_id of the published drive commands."""
    qos_depth: int = Field(5, ge=1, le=10_000)
    """History depth of the subscriptions and the publisher (the sensor-data profile's 5)."""
    stale_timeout_s: float | None = Field(None, gt=0.0, le=10.0)
    """s; overrides ``safety.stale_timeout_s`` on the car when set (sensor latency there is
    real; e.g. 0.15 with a 15 Hz lidar and the particle filter)."""
    stamp_source: Literal["header", "receive"] = "header"
    """Which time the watchdog sees: the message header stamp, or the node's clock on
    receipt ("receive"; use it when the lidar driver's clock is not the host's)."""
    status_period_s: float = Field(5.0, gt=0.0, le=3600.0)
    """Seconds between one-line status logs (rates, plans, safety interventions)."""
    node_name: str = Field("sbamp_twin", min_length=1)
    """The ROS node name."""
