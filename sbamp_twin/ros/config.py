"""The scenario's ``hardware:`` section: how the stack's node and the car bridge meet on
a ROS 2 graph. One typed model shared by both sides, so their topic names always match.

Defaults are the names, types and frames of f1tenth_system (the car) and
f1tenth_gym_ros (its simulator); see ``ros.topics`` for the table and docs/hardware.md.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator

from sbamp_twin.config_model import ConfigModel
from sbamp_twin.errors import ScenarioError


class BridgeConfig(ConfigModel):
    """``hardware.bridge``: the MuJoCo twin served as a ROS 2 car (``sbamp-twin bridge``)."""

    node_name: str = "sbamp_twin_car"
    """The car node's name."""
    drive_timeout_s: float = Field(0.2, gt=0)
    """No drive command for this long (sim time) = zero speed, as ackermann_mux's timeout."""
    clock_hz: float = Field(100.0, gt=0)
    """/clock messages per simulated second. Nodes on use_sim_time fire their timers on
    them, so this is their timers' resolution (10 ms; rcl keeps a 60 Hz timer at 60 Hz on
    average); every such node handles each one in
    its executor (1 kHz saturates a Python executor)."""
    scan_stop_at_s: float | None = Field(None, ge=0)
    """Sim time at which the car stops publishing /scan (keeps simulating): a lidar
    failure for rehearsing the stack's watchdog. None = never."""
    wait_for_drive_s: float = Field(10.0, ge=0)
    """Wall seconds to hold the car (sim time frozen, /clock still published) until the
    first drive command arrives, so a stack that takes a while to start sees the whole
    run; 0 = start at once."""


class HardwareConfig(ConfigModel):
    """``hardware:``: topics, frames and timing of the node on the car (and the bridge)."""

    scan_topic: str = "/scan"
    """sensor_msgs/LaserScan from the lidar driver."""
    odom_topic: str = "/odom"
    """nav_msgs/Odometry the stack tracks (base_link in map); "/pf/pose/odom" for the
    particle filter's pose on the car."""
    pf_odom_topic: str = "/pf/pose/odom"
    """The particle filter's odometry, published by the bridge too."""
    drive_topic: str = "/drive"
    """ackermann_msgs/AckermannDriveStamped: ackermann_mux's navigation input."""
    clock_topic: str = "/clock"
    map_topic: str = "/map"
    tf_topic: str = "/tf"
    tf_static_topic: str = "/tf_static"
    events_topic: str = "/sbamp_twin/events"
    """std_msgs/String: collisions and disturbances, one line each (bridge)."""
    map_frame: str = "map"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    laser_frame: str = "laser"
    drive_frame_id: str = "base_link"
    """header.frame_id of the published drive commands."""
    qos_depth: int = Field(10, ge=1)
    """History depth of publishers and subscriptions (10: what F1TENTH course code uses)."""
    stale_timeout_s: float | None = Field(None, gt=0)
    """Overrides ``safety.stale_timeout_s`` on the car when set."""
    stamp_source: Literal["header", "receive"] = "header"
    """Which time the watchdog sees: the message header stamp, or the node's clock on
    receipt ("receive"; when the lidar driver's clock is not the host's)."""
    use_sim_time: Literal["auto", "on", "off"] = "auto"
    """"auto": follow /clock when a node publishes it at start (the bridge, a simulator)."""
    scan_timeout_s: float = Field(2.0, gt=0)
    """No scan this long after start (or since the last) = a named warning in the log."""
    status_period_s: float = Field(5.0, gt=0)
    """Seconds between one-line status logs (rates, plans, safety interventions)."""
    node_name: str = "sbamp_twin"
    """The stack's ROS node name."""
    bridge: BridgeConfig = BridgeConfig()

    @field_validator("use_sim_time", mode="before")
    @classmethod
    def _yaml_on_off(cls, value: object) -> object:
        # YAML 1.1 reads a bare on/off as a boolean
        return {True: "on", False: "off"}.get(value, value) if isinstance(value, bool) else value

    @field_validator(
        "scan_topic", "odom_topic", "pf_odom_topic", "drive_topic", "clock_topic",
        "map_topic", "tf_topic", "tf_static_topic", "events_topic",
    )  # fmt: skip
    @classmethod
    def _topic_name(cls, value: str) -> str:
        if not value or not value.strip() or " " in value:
            raise ValueError("must be a topic name such as /scan")
        return value


def hardware_config(section: dict[str, Any] | HardwareConfig | None, source: str) -> HardwareConfig:
    """The validated ``hardware:`` section; ``ScenarioError`` names the field and reason."""
    if isinstance(section, HardwareConfig):
        return section
    try:
        return HardwareConfig.model_validate(section or {})
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"])
        raise ScenarioError(f"{source}: hardware.{field}: {err['msg']}") from None


__all__ = ["BridgeConfig", "HardwareConfig", "hardware_config"]
