"""Tests of the rclpy layer. Where rclpy is missing only the rclpy-backed tests skip; the
missing-ROS path (one line, exit code 2, no traceback) is tested everywhere."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sbamp_twin.errors import HardwareUnavailableError, UserInputError
from sbamp_twin.hardware.rclpy_adapter import RCLPY_MISSING, message_class, require_rclpy

HAVE_RCLPY = importlib.util.find_spec("rclpy") is not None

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


@pytest.mark.skipif(HAVE_RCLPY, reason="rclpy is installed here")
def test_require_rclpy_raises_the_actionable_error_when_ros_is_not_sourced() -> None:
    with pytest.raises(HardwareUnavailableError, match="source your ROS 2 installation"):
        require_rclpy()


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


# -- with a real ROS 2 installation ----------------------------------------------------------
def test_rclpy_interface_publishes_and_receives_a_drive_command() -> None:
    pytest.importorskip("rclpy")
    from rclpy.executors import SingleThreadedExecutor

    from sbamp_twin.hardware.convert import ACKERMANN_DRIVE_STAMPED, RclpyTypes, drive_to_ros
    from sbamp_twin.hardware.rclpy_adapter import RclpyInterface
    from sbamp_twin.messages import DriveCommand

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
        assert ticks and ticks[-1] > 0.0
        ros.log("info", "adapter test")
        ros.log("warn", "adapter test")
        executor.shutdown()
    finally:
        ros.close()
