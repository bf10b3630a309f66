"""``run --hardware`` against bad inputs on a real ROS graph, and without ROS at all."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from sbamp_twin.ros.rclpy_adapter import RCLPY_MISSING
from tests.bridge.ros_procs import cli, scenario_file, stop, wait_until

HIDE_RCLPY = textwrap.dedent(
    """
    import runpy, sys
    sys.modules["rclpy"] = None
    sys.argv = ["sbamp-twin", *sys.argv[1:]]
    runpy.run_module("sbamp_twin.cli", run_name="__main__")
    """
)


@pytest.mark.parametrize("command", [["bridge"], ["run", "--hardware"]])
def test_without_ros_the_commands_exit_2_with_the_install_line(
    tmp_path: Path, command: list[str]
) -> None:
    path = scenario_file(tmp_path, "no_ros")
    proc = subprocess.run([sys.executable, "-c", HIDE_RCLPY, command[0], str(path),
                           *command[1:]], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert RCLPY_MISSING.split(":")[0] in proc.stderr
    assert "pip install 'sbamp-twin[ros]'" in proc.stderr.replace("\n", "")


@pytest.mark.slow
@pytest.mark.usefixtures("ros_messages")
def test_a_scan_topic_of_the_wrong_type_is_named_and_the_car_gets_zero_speed(
    tmp_path: Path,
) -> None:
    import rclpy
    from ackermann_msgs.msg import AckermannDriveStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    path = scenario_file(tmp_path, "wrong_type", hardware={"scan_timeout_s": 2.0})
    log = tmp_path / "stack.log"
    rclpy.init()
    node = Node("wrong_scan_publisher")
    pub = node.create_publisher(String, "/scan", 10)
    drives: list[float] = []
    node.create_subscription(AckermannDriveStamped, "/drive",
                             lambda m: drives.append(m.drive.speed), 10)
    node.create_timer(0.05, lambda: pub.publish(String(data="not a scan")))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    stack = cli("run", str(path), "--hardware", "--no-record", log=log)
    try:
        wait_until(lambda: "for 2." in log.read_text() and len(drives) > 60, 90,
                   "the no-scan warning")
        time.sleep(0.5)
    finally:
        code = stop(stack)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    text = log.read_text()
    assert code == 0, text
    assert "/scan carries std_msgs/msg/String, expected sensor_msgs/msg/LaserScan" in text
    assert "no /scan (sensor_msgs/msg/LaserScan) for 2." in text
    assert "Traceback" not in text
    assert drives and all(speed == 0.0 for speed in drives)
