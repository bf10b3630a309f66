"""Conversions between sbamp-twin messages and ROS 2 messages, both ways, written once.

Writing (ours -> ROS) goes through a ``MessageTypes`` factory, so the same functions build
rosbags dataclasses (MCAP recorder, tests against real CDR bytes) and rclpy messages (the
node on the car): the factory resolves a type name such as ``"sensor_msgs/msg/LaserScan"``
to a class and builds array fields in the form that library wants (numpy for rosbags,
``array.array`` for rclpy's sequences).

The factories live in ``ros.msg_defs`` and are re-exported here.

Reading (ROS -> ours) is duck-typed: any object with the ROS field names works, whether it
was deserialized by rosbags, by mcap_ros2 or received by rclpy.

Frames follow REP 105: ``map`` -> ``base_link`` (rear axle centre) -> ``laser``.
This module never imports rclpy or rerun; rosbags is imported only by ``ros2_typestore``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import (
    DriveCommand,
    OccupancyGrid,
    Odometry,
    Path,
    Pose2D,
    Scan,
    Twist2D,
    Waypoint,
)
from sbamp_twin.ros.msg_defs import MessageTypes, RclpyTypes, RosbagsTypes, ros2_typestore

# ROS type names used by sbamp-twin's topics.
LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
ACKERMANN_DRIVE_STAMPED = "ackermann_msgs/msg/AckermannDriveStamped"
PATH = "nav_msgs/msg/Path"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
CLOCK = "rosgraph_msgs/msg/Clock"
STRING = "std_msgs/msg/String"

_NS = 1_000_000_000


# --------------------------------------------------------------------------- time


def time_to_stamp(t: float) -> tuple[int, int]:
    """Seconds -> (sec, nanosec) with 0 <= nanosec < 1e9, rounded to the nearest ns."""
    if not math.isfinite(t):
        raise ValueError(f"cannot convert a non-finite time {t!r} to a ROS stamp")
    sec, nanosec = divmod(round(t * _NS), _NS)
    return int(sec), int(nanosec)


def stamp_to_time(sec: int, nanosec: int) -> float:
    """(sec, nanosec) -> seconds."""
    return float(sec) + float(nanosec) * 1e-9


def time_to_ns(t: float) -> int:
    """Seconds -> integer nanoseconds (the MCAP log time of a message stamped ``t``)."""
    sec, nanosec = time_to_stamp(t)
    return sec * _NS + nanosec


def _stamp_of(msg: Any) -> float:
    s = msg.header.stamp
    return stamp_to_time(s.sec, s.nanosec)


# --------------------------------------------------------------------------- rotations


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """A rotation about +z by ``yaw`` as (x, y, z, w)."""
    h = 0.5 * yaw
    return 0.0, 0.0, math.sin(h), math.cos(h)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about +z) of a quaternion; exact for planar rotations."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


# --------------------------------------------------------------------------- building blocks


def time_msg(types: MessageTypes, t: float) -> Any:
    sec, nanosec = time_to_stamp(t)
    return types.new("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)


def header_msg(types: MessageTypes, t: float, frame_id: str) -> Any:
    return types.new("std_msgs/msg/Header", stamp=time_msg(types, t), frame_id=frame_id)


def pose_msg(types: MessageTypes, pose: Pose2D, z: float = 0.0) -> Any:
    qx, qy, qz, qw = yaw_to_quaternion(pose.theta)
    return types.new(
        "geometry_msgs/msg/Pose",
        position=types.new("geometry_msgs/msg/Point", x=float(pose.x), y=float(pose.y), z=z),
        orientation=types.new("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw),
    )


def pose_from_ros(pose: Any) -> Pose2D:
    """geometry_msgs/Pose (duck-typed) -> planar Pose2D (z, roll and pitch dropped)."""
    q = pose.orientation
    return Pose2D(
        float(pose.position.x), float(pose.position.y), quaternion_to_yaw(q.x, q.y, q.z, q.w)
    )


def _vector3(types: MessageTypes, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return types.new("geometry_msgs/msg/Vector3", x=float(x), y=float(y), z=float(z))


# --------------------------------------------------------------------------- LaserScan


def scan_to_ros(types: MessageTypes, scan: Scan) -> Any:
    """messages.Scan -> sensor_msgs/LaserScan (no intensities)."""
    return types.new(
        LASER_SCAN,
        header=header_msg(types, scan.stamp, scan.frame_id),
        angle_min=float(scan.angle_min),
        angle_max=float(scan.angle_max),
        angle_increment=float(scan.angle_increment),
        time_increment=float(scan.time_increment),
        scan_time=float(scan.scan_time),
        range_min=float(scan.range_min),
        range_max=float(scan.range_max),
        ranges=types.float32_seq(scan.ranges),
        intensities=types.float32_seq(np.zeros(0, dtype=np.float32)),
    )


def scan_from_ros(msg: Any) -> Scan:
    """sensor_msgs/LaserScan -> messages.Scan (inf/nan readings are kept as they are)."""
    return Scan(
        stamp=_stamp_of(msg),
        angle_min=float(msg.angle_min),
        angle_increment=float(msg.angle_increment),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        ranges=np.asarray(msg.ranges, dtype=np.float32).copy(),
        time_increment=float(msg.time_increment),
        scan_time=float(msg.scan_time),
        frame_id=str(msg.header.frame_id),
    )


# --------------------------------------------------------------------------- Odometry


def odometry_to_ros(types: MessageTypes, odom: Odometry) -> Any:
    """messages.Odometry -> nav_msgs/Odometry; the twist is in the child frame (base_link).

    Covariances are all zero: the simulator does not estimate them.
    """
    return types.new(
        ODOMETRY,
        header=header_msg(types, odom.stamp, odom.frame_id),
        child_frame_id=odom.child_frame_id,
        pose=types.new(
            "geometry_msgs/msg/PoseWithCovariance",
            pose=pose_msg(types, odom.pose),
            covariance=types.float64_fixed(np.zeros(36)),
        ),
        twist=types.new(
            "geometry_msgs/msg/TwistWithCovariance",
            twist=types.new(
                "geometry_msgs/msg/Twist",
                linear=_vector3(types, odom.twist.vx, odom.twist.vy),
                angular=_vector3(types, 0.0, 0.0, odom.twist.omega),
            ),
            covariance=types.float64_fixed(np.zeros(36)),
        ),
    )


def odometry_from_ros(msg: Any) -> Odometry:
    """nav_msgs/Odometry -> messages.Odometry (planar part)."""
    tw = msg.twist.twist
    return Odometry(
        stamp=_stamp_of(msg),
        pose=pose_from_ros(msg.pose.pose),
        twist=Twist2D(float(tw.linear.x), float(tw.linear.y), float(tw.angular.z)),
        frame_id=str(msg.header.frame_id),
        child_frame_id=str(msg.child_frame_id),
    )


# --------------------------------------------------------------------------- Ackermann drive


def drive_to_ros(types: MessageTypes, command: DriveCommand, frame_id: str = "base_link") -> Any:
    """messages.DriveCommand -> ackermann_msgs/AckermannDriveStamped (jerk 0)."""
    return types.new(
        ACKERMANN_DRIVE_STAMPED,
        header=header_msg(types, command.stamp, frame_id),
        drive=types.new(
            "ackermann_msgs/msg/AckermannDrive",
            steering_angle=float(command.steering_angle),
            steering_angle_velocity=float(command.steering_angle_velocity),
            speed=float(command.speed),
            acceleration=float(command.acceleration),
            jerk=0.0,
        ),
    )


def drive_from_ros(msg: Any) -> DriveCommand:
    """ackermann_msgs/AckermannDriveStamped -> messages.DriveCommand."""
    d = msg.drive
    return DriveCommand(
        stamp=_stamp_of(msg),
        speed=float(d.speed),
        steering_angle=float(d.steering_angle),
        acceleration=float(d.acceleration),
        steering_angle_velocity=float(d.steering_angle_velocity),
    )


# --------------------------------------------------------------------------- Path


def _path_headings(points: np.ndarray) -> np.ndarray:
    """Heading of each waypoint: along the segment leaving it (the last one repeats)."""
    n = points.shape[0]
    if n < 2:
        return np.zeros(n)
    d = np.diff(points, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.append(yaw, yaw[-1])


def path_to_ros(types: MessageTypes, path: Path) -> Any:
    """messages.Path -> nav_msgs/Path; each pose faces the next waypoint."""
    pts = np.asarray(path.points, dtype=np.float64).reshape(-1, 2)
    yaws = _path_headings(pts)
    poses = [
        types.new(
            "geometry_msgs/msg/PoseStamped",
            header=header_msg(types, path.stamp, path.frame_id),
            pose=pose_msg(types, Pose2D(float(p[0]), float(p[1]), float(yaw))),
        )
        for p, yaw in zip(pts, yaws, strict=True)
    ]
    return types.new(PATH, header=header_msg(types, path.stamp, path.frame_id), poses=poses)


def path_from_ros(msg: Any) -> Path:
    """nav_msgs/Path -> messages.Path (positions only)."""
    pts = np.array(
        [[float(p.pose.position.x), float(p.pose.position.y)] for p in msg.poses],
        dtype=np.float64,
    ).reshape(-1, 2)
    return Path(stamp=_stamp_of(msg), points=pts, frame_id=str(msg.header.frame_id))


# --------------------------------------------------------------------------- OccupancyGrid


def grid_to_ros(types: MessageTypes, grid: OccupancyGrid) -> Any:
    """messages.OccupancyGrid -> nav_msgs/OccupancyGrid (row-major, row = y, int8)."""
    info = types.new(
        "nav_msgs/msg/MapMetaData",
        map_load_time=time_msg(types, grid.stamp),
        resolution=float(grid.resolution),
        width=grid.width,
        height=grid.height,
        origin=pose_msg(types, grid.origin),
    )
    return types.new(
        OCCUPANCY_GRID,
        header=header_msg(types, grid.stamp, grid.frame_id),
        info=info,
        data=types.int8_seq(grid.data),
    )


def grid_from_ros(msg: Any) -> OccupancyGrid:
    """nav_msgs/OccupancyGrid -> messages.OccupancyGrid."""
    info = msg.info
    height, width = int(info.height), int(info.width)
    data = np.asarray(msg.data, dtype=np.int8)
    if data.size != height * width:
        raise UserInputError(
            f"OccupancyGrid has {data.size} cells but info says {height}x{width}; "
            "the message is corrupt or truncated"
        )
    return OccupancyGrid(
        stamp=_stamp_of(msg),
        resolution=float(info.resolution),
        origin=pose_from_ros(info.origin),
        data=data.reshape(height, width).copy(),
        frame_id=str(msg.header.frame_id),
    )


# --------------------------------------------------------------------------- waypoint


def waypoint_to_ros(types: MessageTypes, waypoint: Waypoint) -> Any:
    """messages.Waypoint -> geometry_msgs/PointStamped (index and flags are not carried)."""
    return types.new(
        POINT_STAMPED,
        header=header_msg(types, waypoint.stamp, waypoint.frame_id),
        point=types.new("geometry_msgs/msg/Point", x=float(waypoint.x), y=float(waypoint.y), z=0.0),
    )


# --------------------------------------------------------------------------- clock, text


def clock_to_ros(types: MessageTypes, t: float) -> Any:
    """Sim time -> rosgraph_msgs/Clock."""
    return types.new(CLOCK, clock=time_msg(types, t))


def string_to_ros(types: MessageTypes, text: str) -> Any:
    """Text -> std_msgs/String."""
    return types.new(STRING, data=text)


# --------------------------------------------------------------------------- TF


@dataclass(frozen=True, slots=True)
class FrameTransform:
    """The pose of ``child`` in ``parent`` at ``stamp`` (one geometry_msgs/TransformStamped)."""

    stamp: float
    parent: str
    child: str
    pose: Pose2D
    z: float = 0.0


def transform_to_ros(types: MessageTypes, tf: FrameTransform) -> Any:
    """FrameTransform -> geometry_msgs/TransformStamped."""
    qx, qy, qz, qw = yaw_to_quaternion(tf.pose.theta)
    return types.new(
        "geometry_msgs/msg/TransformStamped",
        header=header_msg(types, tf.stamp, tf.parent),
        child_frame_id=tf.child,
        transform=types.new(
            "geometry_msgs/msg/Transform",
            translation=_vector3(types, tf.pose.x, tf.pose.y, tf.z),
            rotation=types.new("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw),
        ),
    )


def tf_message_to_ros(types: MessageTypes, transforms: Sequence[FrameTransform]) -> Any:
    """A list of FrameTransforms -> tf2_msgs/TFMessage."""
    return types.new(TF_MESSAGE, transforms=[transform_to_ros(types, tf) for tf in transforms])


def tf_message_from_ros(msg: Any) -> list[FrameTransform]:
    """tf2_msgs/TFMessage -> FrameTransforms (planar part)."""
    out: list[FrameTransform] = []
    for ts in msg.transforms:
        tr, q = ts.transform.translation, ts.transform.rotation
        out.append(
            FrameTransform(
                stamp=_stamp_of(ts),
                parent=str(ts.header.frame_id),
                child=str(ts.child_frame_id),
                pose=Pose2D(float(tr.x), float(tr.y), quaternion_to_yaw(q.x, q.y, q.z, q.w)),
                z=float(tr.z),
            )
        )
    return out


__all__ = [
    "ACKERMANN_DRIVE_STAMPED",
    "CLOCK",
    "LASER_SCAN",
    "OCCUPANCY_GRID",
    "ODOMETRY",
    "PATH",
    "POINT_STAMPED",
    "STRING",
    "TF_MESSAGE",
    "FrameTransform",
    "MessageTypes",
    "RclpyTypes",
    "RosbagsTypes",
    "clock_to_ros",
    "drive_from_ros",
    "drive_to_ros",
    "grid_from_ros",
    "grid_to_ros",
    "header_msg",
    "odometry_from_ros",
    "odometry_to_ros",
    "path_from_ros",
    "path_to_ros",
    "pose_from_ros",
    "pose_msg",
    "quaternion_to_yaw",
    "ros2_typestore",
    "scan_from_ros",
    "scan_to_ros",
    "stamp_to_time",
    "string_to_ros",
    "tf_message_from_ros",
    "tf_message_to_ros",
    "time_msg",
    "time_to_ns",
    "time_to_stamp",
    "transform_to_ros",
    "waypoint_to_ros",
    "yaw_to_quaternion",
]
