"""The recorder's CDR encoders produce rosbags' bytes."""

from __future__ import annotations

import numpy as np
import pytest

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
from sbamp_twin.ros.cdr import FixedLayoutCdr, serialize_cdr


def _messages(types: cv.RosbagsTypes, rng: np.random.Generator) -> list[tuple[str, object]]:
    t = float(rng.uniform(0, 1e5))
    pose = Pose2D(*rng.normal(0, 30, 3))
    ranges = rng.uniform(0, 20, int(rng.integers(0, 9))).astype(np.float32)
    grid = rng.integers(-1, 101, (int(rng.integers(1, 5)), int(rng.integers(1, 5))))
    frame = "f" * int(rng.integers(0, 7))  # string lengths move every later alignment
    return [
        (cv.ODOMETRY, cv.odometry_to_ros(types, Odometry(t, pose, Twist2D(1.0, 2.0, 3.0)))),
        (cv.LASER_SCAN, cv.scan_to_ros(types, Scan(t, -1.0, 0.01, 0.1, 9.0, ranges))),
        (cv.ACKERMANN_DRIVE_STAMPED, cv.drive_to_ros(types, DriveCommand(t, 1.5, -0.2), frame)),
        (cv.PATH, cv.path_to_ros(types, Path(t, rng.normal(0, 5, (3, 2)), frame))),
        (cv.OCCUPANCY_GRID, cv.grid_to_ros(types, OccupancyGrid(t, 0.05, pose, grid, frame))),
        (cv.POINT_STAMPED, cv.waypoint_to_ros(types, Waypoint(t, 1.0, 2.0, 3, frame_id=frame))),
        (
            cv.TF_MESSAGE,
            cv.tf_message_to_ros(
                types,
                [
                    cv.FrameTransform(t, frame, "laser", pose, 0.12),
                    cv.FrameTransform(t, "a", "b", pose),
                ],
            ),
        ),
        ("std_msgs/msg/String", types.new("std_msgs/msg/String", data=frame + "é")),
    ]


@pytest.mark.parametrize("seed", range(6))
def test_serialize_cdr_equals_rosbags_for_every_recorded_type(seed: int) -> None:
    types = cv.RosbagsTypes()
    store = types.typestore
    for typename, msg in _messages(types, np.random.default_rng(seed)):
        assert serialize_cdr(store, msg, typename) == bytes(store.serialize_cdr(msg, typename))


def test_fixed_layout_rows_equal_rosbags_per_message() -> None:
    types = cv.RosbagsTypes()
    store = types.typestore
    fields = [
        ("header.stamp.sec", "<i4"),
        ("header.stamp.nanosec", "<u4"),
        ("point.x", "<f8"),
        ("point.y", "<f8"),
    ]
    enc = FixedLayoutCdr(
        store, cv.POINT_STAMPED, cv.waypoint_to_ros(types, Waypoint(0, 0, 0, 0)), fields
    )
    rng = np.random.default_rng(0)
    wps = [Waypoint(float(t), *rng.normal(0, 9, 2), 0) for t in rng.uniform(0, 1e4, 10)]
    rows = np.array([(*cv.time_to_stamp(w.stamp), w.x, w.y) for w in wps])
    want = [bytes(store.serialize_cdr(cv.waypoint_to_ros(types, w), cv.POINT_STAMPED)) for w in wps]
    assert enc.encode(rows) == want


def test_fixed_layout_rejects_an_array_of_the_wrong_length() -> None:
    types = cv.RosbagsTypes()
    scan = Scan(0.0, -1.0, 0.01, 0.1, 9.0, np.zeros(4, np.float32))
    enc = FixedLayoutCdr(
        types.typestore, cv.LASER_SCAN, cv.scan_to_ros(types, scan), [], [("ranges", "<f4", 4)]
    )
    with pytest.raises(ValueError, match="template of 4"):
        enc.encode_one([], [np.zeros(5, np.float32)])
