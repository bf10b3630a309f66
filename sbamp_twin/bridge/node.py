"""The car's side of the ROS graph: what f1tenth_system (or f1tenth_gym_ros) publishes,
served from the twin, and the drive commands it takes.

Mirror image of ``hardware.node.StackNode``: that node subscribes what this one
publishes (scan, odometry) and publishes what this one subscribes (``/drive``). Drive
commands follow ackermann_mux's rule: the latest command holds for ``drive_timeout_s``,
after which the car gets zero speed (steering held). Times are the bridge's sim time.

Frames: ``map -> odom`` is the identity (the twin's odometry is the particle filter's
pose), ``odom -> base_link`` the measured pose, ``base_link -> laser`` static.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field, replace
from typing import Any

from sbamp_twin.hardware.node import RosInterface
from sbamp_twin.messages import DriveCommand, OccupancyGrid, Odometry, Pose2D, Scan
from sbamp_twin.ros import convert as cv
from sbamp_twin.ros.config import HardwareConfig
from sbamp_twin.ros.topics import TOPICS

WATCH_PERIOD_S = 1.0


@dataclass
class DriveLink:
    """What came in on the drive topic (sim times)."""

    received: int = 0
    first_s: float | None = None
    last_s: float | None = None
    timeouts: list[float] = field(default_factory=list)  # sim times the timeout fired
    timed_out: bool = True  # no command yet = zero speed

    def rate_hz(self) -> float | None:
        if self.received < 2 or self.first_s is None or self.last_s is None:
            return None
        span = self.last_s - self.first_s
        return (self.received - 1) / span if span > 0 else None


class CarNode:
    """Publishes the twin's sensors and frames; takes ``/drive`` with a timeout."""

    def __init__(
        self,
        ros: RosInterface,
        config: HardwareConfig,
        types: cv.MessageTypes,
        *,
        laser_offset: Pose2D,
        laser_z: float = 0.0,
    ) -> None:
        self.ros, self.config, self.types = ros, config, types
        self.laser_offset, self.laser_z = laser_offset, laser_z
        self.sim_time = 0.0  # written by the sim loop, read by the drive callback
        self.link = DriveLink()
        self._lock = threading.Lock()
        self._latest: DriveCommand | None = None
        self._latest_s = -math.inf
        self._last_watch = -math.inf
        self._reported: set[str] = set()
        self._pubs: dict[str, Any] = {}
        for spec in TOPICS:
            if spec.publisher == "car":
                self._pubs[spec.field] = ros.publisher(spec.name(config), spec.type, spec.qos)
        ros.subscribe(config.drive_topic, cv.ACKERMANN_DRIVE_STAMPED, self.on_drive, "reliable")

    # -- in -------------------------------------------------------------------------------
    def on_drive(self, msg: Any) -> None:
        command = cv.drive_from_ros(msg)
        broken = not (math.isfinite(command.speed) and math.isfinite(command.steering_angle))
        with self._lock:
            t = self.sim_time
            if broken:  # a controller's division by zero: stop, steering held
                held = self._latest.steering_angle if self._latest is not None else 0.0
                bad = command
                command = replace(command, speed=0.0, steering_angle=held, acceleration=0.0,
                                  steering_angle_velocity=0.0)
                if "drive_not_finite" not in self._reported:
                    self._reported.add("drive_not_finite")
                    self.publish_event(
                        f"{self.config.drive_topic} speed {bad.speed!r}, steering "
                        f"{bad.steering_angle!r} at t={t:.3f} s: not a number, zero speed "
                        "(steering held) until a finite command arrives")
            elif "drive_not_finite" in self._reported:
                self._reported.discard("drive_not_finite")
                self.publish_event(f"{self.config.drive_topic} is finite again at t={t:.3f} s")
            self._latest, self._latest_s = command, t
            self.link.received += 1
            if self.link.first_s is None:
                self.link.first_s = t
            self.link.last_s = t

    def command(self, t: float, steering_now: float) -> tuple[DriveCommand, bool]:
        """The command for the car at ``t`` and whether it is fresh; after the timeout
        (or before any command) zero speed with the current steering."""
        with self._lock:
            latest, at = self._latest, self._latest_s
        fresh = latest is not None and t - at <= self.config.bridge.drive_timeout_s
        if fresh and latest is not None:
            if self.link.timed_out:
                self.link.timed_out = False
            return latest, True
        if not self.link.timed_out:
            self.link.timed_out = True
            self.link.timeouts.append(t)
            self.publish_event(
                f"drive timeout: no {self.config.drive_topic} for "
                f"{self.config.bridge.drive_timeout_s:g} s at t={t:.3f} s, zero speed"
            )
        return DriveCommand(t, 0.0, steering_now), False

    def has_stack(self) -> bool:
        """Whether some node publishes the drive topic."""
        counter = getattr(self.ros, "publishers_of", None)
        return bool(counter(self.config.drive_topic)) if counter else True

    def watch(self, t: float) -> None:
        """A named warning when the drive topic carries another type."""
        if t - self._last_watch < WATCH_PERIOD_S:
            return
        self._last_watch = t
        topic = self.config.drive_topic
        wrong = [t for t in self.ros.topic_types(topic) if t != cv.ACKERMANN_DRIVE_STAMPED]
        if wrong:
            if "drive_type" not in self._reported:
                self._reported.add("drive_type")
                self.ros.log("error", f"{topic} carries {', '.join(wrong)}, expected "
                             f"{cv.ACKERMANN_DRIVE_STAMPED}: the car stays at zero speed")
        else:
            self._reported.discard("drive_type")

    # -- out ------------------------------------------------------------------------------
    def publish_clock(self, t: float) -> None:
        self._pubs["clock_topic"].publish(cv.clock_to_ros(self.types, t))

    def publish_scan(self, scan: Scan) -> None:
        scan = replace(scan, frame_id=self.config.laser_frame)
        self._pubs["scan_topic"].publish(cv.scan_to_ros(self.types, scan))

    def publish_odometry(self, odom: Odometry) -> None:
        """The pose as the particle filter's (map) and the odometry's (odom), and /tf."""
        c = self.config
        pf = replace(odom, frame_id=c.map_frame, child_frame_id=c.base_frame)
        self._pubs["pf_odom_topic"].publish(cv.odometry_to_ros(self.types, pf))
        wheel = replace(odom, frame_id=c.odom_frame, child_frame_id=c.base_frame)
        self._pubs["odom_topic"].publish(cv.odometry_to_ros(self.types, wheel))
        tfs = [
            cv.FrameTransform(odom.stamp, c.map_frame, c.odom_frame, Pose2D(0.0, 0.0, 0.0)),
            cv.FrameTransform(odom.stamp, c.odom_frame, c.base_frame, odom.pose),
        ]
        self._pubs["tf_topic"].publish(cv.tf_message_to_ros(self.types, tfs))

    def publish_static(self, grid: OccupancyGrid) -> None:
        """``/map`` and ``/tf_static`` (both transient local: late subscribers get them)."""
        c = self.config
        grid = replace(grid, frame_id=c.map_frame)
        self._pubs["map_topic"].publish(cv.grid_to_ros(self.types, grid))
        laser = cv.FrameTransform(grid.stamp, c.base_frame, c.laser_frame, self.laser_offset,
                                  z=self.laser_z)
        self._pubs["tf_static_topic"].publish(cv.tf_message_to_ros(self.types, [laser]))

    def publish_event(self, text: str) -> None:
        self._pubs["events_topic"].publish(cv.string_to_ros(self.types, text))
        self.ros.log("info", text)


__all__ = ["CarNode", "DriveLink"]
