"""The one topic table: what the car publishes and what the stack publishes.

The car side is f1tenth_system on the physical car, f1tenth_gym_ros in its simulator, or
``sbamp-twin bridge`` (the MuJoCo twin); the stack side is ``sbamp-twin run --hardware``
(``hardware.node.StackNode``) or any F1TENTH ROS 2 node. The two nodes are mirror
images: each row is published by one side and subscribed by the other. Names come from
``ros.config.HardwareConfig`` (defaults: f1tenth_system's).

QoS: everything the car publishes is *reliable* (depth 10): a reliable publisher serves
both the reliable depth-10 subscriptions of most F1TENTH course code and sensor-data
(best-effort) subscribers, where a best-effort publisher would silently starve the
former. The stack subscribes with the sensor-data profile (best effort), which matches
both a real lidar driver's best-effort publisher and the bridge's reliable one. ``/map``
and ``/tf_static`` are transient local ("latched"), so a late subscriber still gets them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sbamp_twin.ros.config import HardwareConfig
from sbamp_twin.ros.convert import (
    ACKERMANN_DRIVE_STAMPED,
    CLOCK,
    LASER_SCAN,
    OCCUPANCY_GRID,
    ODOMETRY,
    STRING,
    TF_MESSAGE,
)

Side = Literal["car", "stack"]
PublisherQoS = Literal["reliable", "latched"]


@dataclass(frozen=True)
class TopicSpec:
    """One row: the ``HardwareConfig`` field naming it, its type, who publishes it."""

    field: str
    type: str
    publisher: Side
    qos: PublisherQoS
    f1tenth_system: str
    f1tenth_gym_ros: str
    what: str

    def name(self, config: HardwareConfig) -> str:
        return str(getattr(config, self.field))


TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("scan_topic", LASER_SCAN, "car", "reliable", "/scan", "/scan",
              "lidar scan, frame laser"),
    TopicSpec("odom_topic", ODOMETRY, "car", "reliable", "/odom", "/ego_racecar/odom",
              "odometry of base_link (frame odom)"),
    TopicSpec("pf_odom_topic", ODOMETRY, "car", "reliable", "/pf/pose/odom", "-",
              "particle-filter pose of base_link in map"),
    TopicSpec("tf_topic", TF_MESSAGE, "car", "reliable", "/tf", "/tf",
              "map -> odom -> base_link"),
    TopicSpec("tf_static_topic", TF_MESSAGE, "car", "latched", "/tf_static", "/tf_static",
              "base_link -> laser"),
    TopicSpec("map_topic", OCCUPANCY_GRID, "car", "latched", "/map", "/map",
              "occupancy grid of the track (transient local)"),
    TopicSpec("clock_topic", CLOCK, "car", "reliable", "-", "-",
              "sim time for nodes on use_sim_time (bridge only)"),
    TopicSpec("events_topic", STRING, "car", "reliable", "-", "-",
              "collisions and disturbances (bridge only)"),
    TopicSpec("drive_topic", ACKERMANN_DRIVE_STAMPED, "stack", "reliable", "/drive", "/drive",
              "speed + steering (ackermann_mux's navigation input)"),
)


def topic(field: str) -> TopicSpec:
    """The row of ``field`` (e.g. ``"scan_topic"``)."""
    for spec in TOPICS:
        if spec.field == field:
            return spec
    raise KeyError(field)


__all__ = [
    "TOPICS",
    "TopicSpec",
    "topic",
]
