"""Tests of the rclpy layer: real nodes exchanging real messages over loopback DDS, and the
missing-ROS path (one line, exit code 2, no traceback) with rclpy hidden."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sbamp_twin.errors import HardwareUnavailableError, UserInputError
from sbamp_twin.ros.rclpy_adapter import RCLPY_MISSING, message_class

# Runs ``python -m sbamp_twin.hardware ARGS`` with rclpy made unimportable, whether or not
# this machine has ROS 2 (a None entry in sys.modules makes ``import rclpy`` fail).
HIDE_RCLPY = textwrap.dedent(
    """
    import runpy, sys
    sys.modules["rclpy"] = None
    sys.argv = ["sbamp_twin.hardware", *sys.argv[1:]]
    runpy.run_module("sbamp_twin.hardware", run_name="__main__")
    """
)


def run_module_without_rclpy(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", HIDE_RCLPY, *args],
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_missing_rclpy_gives_one_line_and_exit_code_2(tmp_path: Path) -> None:
    # Not even valid YAML: ROS must be checked before the scenario is parsed.
    scenario = tmp_path / "car.yaml"
    scenario.write_text("this: is: not [valid yaml\n")
    proc = run_module_without_rclpy(str(scenario))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines == [f"error: {RCLPY_MISSING}"]
    assert "source /opt/ros/jazzy/setup.bash" in lines[0]
    assert "pip install 'sbamp-twin[ros]'" in lines[0]


def test_missing_scenario_file_is_reported_before_ros(tmp_path: Path) -> None:
    proc = run_module_without_rclpy(str(tmp_path / "nope.yaml"))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"error: scenario file not found: {tmp_path / 'nope.yaml'}"
    ]


def test_help_documents_the_command() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "sbamp_twin.hardware", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0
    assert "SCENARIO" in proc.stdout and "ROS 2" in proc.stdout


def test_message_class_resolves_ros_type_names_via_importlib(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pkg = tmp_path / "fake_msgs" / "msg"
    pkg.mkdir(parents=True)
    (tmp_path / "fake_msgs" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("class Ping:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert message_class("fake_msgs/msg/Ping").__name__ == "Ping"
    with pytest.raises(UserInputError, match="no message 'Pong'"):
        message_class("fake_msgs/msg/Pong")
    with pytest.raises(HardwareUnavailableError, match="not found"):
        message_class("no_such_msgs/msg/Thing")
    with pytest.raises(UserInputError, match="pkg/msg/Name"):
        message_class("LaserScan")


# -- with real ROS 2 ----------------------------------------------------------------------
def _spin_until(executor: object, done: object, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:  # type: ignore[operator]
        executor.spin_once(timeout_sec=0.05)  # type: ignore[attr-defined]


def test_rclpy_interface_publishes_and_receives_a_drive_command(ros_messages: None) -> None:
    from rclpy.executors import SingleThreadedExecutor

    from sbamp_twin.messages import DriveCommand
    from sbamp_twin.ros.convert import ACKERMANN_DRIVE_STAMPED, RclpyTypes, drive_to_ros
    from sbamp_twin.ros.rclpy_adapter import RclpyInterface

    ros = RclpyInterface("sbamp_twin_test_adapter")
    try:
        received: list[object] = []
        ticks: list[float] = []
        ros.subscribe("/sbamp_twin_test/drive", ACKERMANN_DRIVE_STAMPED, received.append, "sensor")
        pub = ros.publisher("/sbamp_twin_test/drive", ACKERMANN_DRIVE_STAMPED)
        ros.timer(0.01, lambda: ticks.append(ros.now()), "control")
        executor = SingleThreadedExecutor()
        executor.add_node(ros.node)
        msg = drive_to_ros(RclpyTypes(), DriveCommand(ros.now(), 0.5, 0.1), "base_link")
        deadline = time.monotonic() + 5.0
        while not received and time.monotonic() < deadline:
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.05)
        assert received and received[0].drive.speed == pytest.approx(0.5)
        assert received[0].drive.steering_angle == pytest.approx(0.1)
        _spin_until(executor, lambda: len(ticks) >= 3)
        assert len(ticks) >= 3 and ticks[-1] > ticks[0] > 0.0
        assert ros.topic_types("/sbamp_twin_test/drive") == [ACKERMANN_DRIVE_STAMPED]
        ros.log("info", "adapter test")
        ros.log("warn", "adapter test")
        executor.shutdown()
    finally:
        ros.close()


def test_scan_tf_and_a_latched_map_round_trip_through_rclpy(ros_messages: None) -> None:
    """Every type the car publishes, built by ros.convert, received and read back."""
    import numpy as np
    from rclpy.executors import SingleThreadedExecutor

    from sbamp_twin.messages import OccupancyGrid, Pose2D, Scan
    from sbamp_twin.ros import convert as cv
    from sbamp_twin.ros.rclpy_adapter import RclpyInterface

    types = cv.RclpyTypes()
    ros = RclpyInterface("sbamp_twin_test_roundtrip")
    try:
        got: dict[str, object] = {}
        scan = Scan(1.5, -2.35, 0.0058, 0.05, 25.0, np.linspace(1, 5, 812, dtype=np.float32))
        grid = OccupancyGrid(2.0, 0.05, Pose2D(-1.0, -2.0, 0.0),
                             np.arange(12, dtype=np.int8).reshape(3, 4))
        tf = cv.FrameTransform(3.0, "odom", "base_link", Pose2D(1.0, 2.0, 0.5))
        pub_map = ros.publisher("/sbamp_twin_test/map", cv.OCCUPANCY_GRID, "latched")
        pub_map.publish(cv.grid_to_ros(types, grid))  # before anyone subscribes
        pub_scan = ros.publisher("/sbamp_twin_test/scan", cv.LASER_SCAN)
        pub_tf = ros.publisher("/sbamp_twin_test/tf", cv.TF_MESSAGE)
        ros.subscribe("/sbamp_twin_test/scan", cv.LASER_SCAN,
                      lambda m: got.setdefault("scan", m), "sensor")
        ros.subscribe("/sbamp_twin_test/tf", cv.TF_MESSAGE,
                      lambda m: got.setdefault("tf", m), "reliable")
        from rclpy.qos import DurabilityPolicy, QoSProfile

        ros.node.create_subscription(  # a late, transient-local subscriber still gets it
            message_class(cv.OCCUPANCY_GRID),
            "/sbamp_twin_test/map", lambda m: got.setdefault("map", m),
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        executor = SingleThreadedExecutor()
        executor.add_node(ros.node)
        deadline = time.monotonic() + 5.0
        while len(got) < 3 and time.monotonic() < deadline:
            pub_scan.publish(cv.scan_to_ros(types, scan))
            pub_tf.publish(cv.tf_message_to_ros(types, [tf]))
            executor.spin_once(timeout_sec=0.05)
        back = cv.scan_from_ros(got["scan"])
        assert back.stamp == pytest.approx(1.5) and back.ranges.shape == (812,)
        np.testing.assert_allclose(back.ranges, scan.ranges)
        (t,) = cv.tf_message_from_ros(got["tf"])
        assert (t.parent, t.child) == ("odom", "base_link")
        assert t.pose.theta == pytest.approx(0.5)
        np.testing.assert_array_equal(cv.grid_from_ros(got["map"]).data, grid.data)
        executor.shutdown()
    finally:
        ros.close()
