"""ROS 2 conversions checked against real message definitions and CDR bytes (rosbags)."""

from __future__ import annotations

import array
import math
import struct
import sys
import types as pytypes
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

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
from sbamp_twin.ros import convert as cv

TYPES = cv.RosbagsTypes()
STORE = TYPES.typestore


def cdr_round_trip(msg: Any, typename: str) -> Any:
    return STORE.deserialize_cdr(STORE.serialize_cdr(msg, typename), typename)


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_time_to_stamp_is_normalised_and_inverts(t: float) -> None:
    sec, nanosec = cv.time_to_stamp(t)
    assert 0 <= nanosec < 1_000_000_000
    assert cv.stamp_to_time(sec, nanosec) == pytest.approx(t, abs=1e-9)


def test_time_to_stamp_rounds_to_nearest_nanosecond() -> None:
    assert cv.time_to_stamp(1.9999999999) == (2, 0)
    assert cv.time_to_stamp(-0.5) == (-1, 500_000_000)
    with pytest.raises(ValueError, match="non-finite"):
        cv.time_to_stamp(math.nan)


@given(st.floats(min_value=-math.pi + 1e-9, max_value=math.pi - 1e-9))
def test_yaw_survives_quaternion_round_trip(yaw: float) -> None:
    q = cv.yaw_to_quaternion(yaw)
    assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-12)
    assert cv.quaternion_to_yaw(*q) == pytest.approx(yaw, abs=1e-12)


def test_scan_round_trips_through_cdr_including_inf_and_nan() -> None:
    ranges = np.linspace(0.1, 9.0, 812, dtype=np.float32)
    ranges[3], ranges[10], ranges[20] = np.inf, -np.inf, np.nan
    scan = Scan(12.5, -2.35, 0.0058, 0.05, 25.0, ranges, time_increment=1e-5, scan_time=1 / 15)
    back = cv.scan_from_ros(cdr_round_trip(cv.scan_to_ros(TYPES, scan), cv.LASER_SCAN))
    np.testing.assert_array_equal(back.ranges, scan.ranges)  # equal_nan by default
    assert back.stamp == pytest.approx(12.5)
    assert back.angle_min == pytest.approx(scan.angle_min, rel=1e-7)
    assert back.angle_increment == pytest.approx(scan.angle_increment, rel=1e-7)
    assert back.scan_time == pytest.approx(1 / 15, rel=1e-7)
    assert back.frame_id == "laser"


def test_scan_angle_max_matches_last_beam() -> None:
    scan = Scan(0.0, -1.0, 0.5, 0.05, 25.0, np.ones(5, dtype=np.float32))
    msg = cv.scan_to_ros(TYPES, scan)
    assert msg.angle_max == pytest.approx(1.0)


def test_odometry_round_trips_with_twist_in_child_frame() -> None:
    odom = Odometry(3.25, Pose2D(1.5, -2.0, 2.9), Twist2D(4.0, 0.25, -0.7))
    msg = cdr_round_trip(cv.odometry_to_ros(TYPES, odom), cv.ODOMETRY)
    assert (msg.header.frame_id, msg.child_frame_id) == ("map", "base_link")
    assert msg.twist.twist.linear.x == 4.0
    back = cv.odometry_from_ros(msg)
    assert back.stamp == pytest.approx(3.25)
    assert back.pose.as_array() == pytest.approx(odom.pose.as_array(), abs=1e-12)
    assert (back.twist.vx, back.twist.vy, back.twist.omega) == (4.0, 0.25, -0.7)


def test_drive_command_round_trips_as_ackermann_drive_stamped() -> None:
    cmd = DriveCommand(1.5, -1.25, 0.3, acceleration=2.0, steering_angle_velocity=0.5)
    back = cv.drive_from_ros(
        cdr_round_trip(cv.drive_to_ros(TYPES, cmd), cv.ACKERMANN_DRIVE_STAMPED)
    )
    assert back.stamp == pytest.approx(1.5)
    assert back.speed == -1.25  # exactly representable in float32
    assert back.steering_angle == pytest.approx(0.3, rel=1e-7)
    assert back.acceleration == 2.0
    assert back.steering_angle_velocity == 0.5


def test_ackermann_cdr_bytes_match_the_public_msg_layout() -> None:
    """Hand-packed little-endian CDR of AckermannDriveStamped (header, then 5 float32)."""
    cmd = DriveCommand(2.000000003, 1.5, -0.25, acceleration=0.125, steering_angle_velocity=3.0)
    raw = bytes(STORE.serialize_cdr(cv.drive_to_ros(TYPES, cmd), cv.ACKERMANN_DRIVE_STAMPED))
    frame = b"base_link\x00"
    expected = b"\x00\x01\x00\x00" + struct.pack("<iI", 2, 3) + struct.pack("<I", len(frame))
    expected += frame + b"\x00" * (-len(frame) % 4)  # pad to the float32 alignment
    expected += struct.pack("<5f", -0.25, 3.0, 1.5, 0.125, 0.0)
    assert raw == expected


def test_ackermann_schema_text_lists_its_fields_in_ros_order() -> None:
    text, _ = STORE.generate_msgdef(cv.ACKERMANN_DRIVE_STAMPED, ros_version=2)
    drive = text.split("MSG: ackermann_msgs/AckermannDrive")[1].split()
    assert drive[1::2] == [
        "steering_angle",
        "steering_angle_velocity",
        "speed",
        "acceleration",
        "jerk",
    ]


def test_grid_round_trips_row_major_int8() -> None:
    data = np.full((3, 5), -1, dtype=np.int8)
    data[0, 4] = 100  # row = y: the first row is the lowest y
    data[2, 0] = 0
    grid = OccupancyGrid(7.0, 0.05, Pose2D(-1.0, 2.0, 0.0), data)
    msg = cdr_round_trip(cv.grid_to_ros(TYPES, grid), cv.OCCUPANCY_GRID)
    assert (msg.info.width, msg.info.height) == (5, 3)
    assert msg.data[4] == 100 and msg.data[10] == 0
    back = cv.grid_from_ros(msg)
    np.testing.assert_array_equal(back.data, data)
    assert back.origin == Pose2D(-1.0, 2.0, 0.0)
    assert back.resolution == pytest.approx(0.05)


def test_grid_with_wrong_cell_count_is_rejected() -> None:
    grid = OccupancyGrid(0.0, 0.1, Pose2D(0.0, 0.0, 0.0), np.zeros((2, 2), dtype=np.int8))
    msg = cv.grid_to_ros(TYPES, grid)
    msg.info.width = 3
    with pytest.raises(UserInputError, match="2x3"):
        cv.grid_from_ros(msg)


def test_path_round_trips_and_poses_face_the_next_waypoint() -> None:
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    msg = cdr_round_trip(cv.path_to_ros(TYPES, Path(4.0, pts)), cv.PATH)
    yaws = [cv.pose_from_ros(p.pose).theta for p in msg.poses]
    assert yaws == pytest.approx([0.0, math.pi / 2, math.pi / 2])
    back = cv.path_from_ros(msg)
    np.testing.assert_allclose(back.points, pts)
    assert back.stamp == pytest.approx(4.0)


def test_waypoint_becomes_point_stamped_in_map() -> None:
    msg = cdr_round_trip(cv.waypoint_to_ros(TYPES, Waypoint(1.0, 3.0, -4.0, 17)), cv.POINT_STAMPED)
    assert (msg.point.x, msg.point.y, msg.point.z) == (3.0, -4.0, 0.0)
    assert msg.header.frame_id == "map"


def test_tf_message_round_trips_several_transforms() -> None:
    tfs = [
        cv.FrameTransform(2.0, "map", "base_link", Pose2D(1.0, 2.0, 0.5)),
        cv.FrameTransform(2.0, "base_link", "laser", Pose2D(0.275, 0.0, 0.0), z=0.12),
    ]
    back = cv.tf_message_from_ros(cdr_round_trip(cv.tf_message_to_ros(TYPES, tfs), cv.TF_MESSAGE))
    assert [(b.parent, b.child) for b in back] == [("map", "base_link"), ("base_link", "laser")]
    assert back[0].pose.as_array() == pytest.approx([1.0, 2.0, 0.5])
    assert back[1].z == pytest.approx(0.12)


def test_unknown_type_in_typestore_says_how_to_register_it() -> None:
    with pytest.raises(UserInputError, match="register"):
        TYPES.new("foo_msgs/msg/Bar")


class _FakeRosMessage:
    """Stands in for an rclpy generated class: keyword fields, strict sequence setters."""

    def __init__(self, **fields: Any) -> None:
        for name, value in fields.items():
            if name in ("ranges", "intensities"):
                assert isinstance(value, array.array) and value.typecode == "f"
            setattr(self, name, value)


def test_rclpy_factory_builds_array_array_fields_from_importable_modules(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    for pkg, names in {
        "sensor_msgs": ["LaserScan"],
        "std_msgs": ["Header"],
        "builtin_interfaces": ["Time"],
    }.items():
        module = pytypes.ModuleType(f"{pkg}.msg")
        for name in names:
            setattr(module, name, type(name, (_FakeRosMessage,), {}))
        monkeypatch.setitem(sys.modules, pkg, pytypes.ModuleType(pkg))
        monkeypatch.setitem(sys.modules, f"{pkg}.msg", module)
    scan = Scan(1.0, -1.0, 0.5, 0.05, 25.0, np.array([1.0, np.inf, 2.0], dtype=np.float32))
    msg = cv.scan_to_ros(cv.RclpyTypes(), scan)
    assert type(msg).__name__ == "LaserScan"
    assert list(msg.ranges) == [1.0, math.inf, 2.0]
    assert cv.scan_from_ros(msg).ranges.tolist() == [1.0, math.inf, 2.0]  # duck-typed back


def test_rclpy_factory_without_ros_names_the_package_to_source() -> None:
    with pytest.raises(UserInputError, match="source"):
        cv.RclpyTypes().new("nonexistent_pkg_for_test/msg/Foo")
