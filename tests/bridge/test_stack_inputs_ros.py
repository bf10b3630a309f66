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


@pytest.mark.slow
@pytest.mark.usefixtures("ros_messages")
def test_a_blind_lidar_and_a_restarted_sim_clock_are_named_and_the_car_drives_again(
    tmp_path: Path,
) -> None:
    """Over real DDS, a test node is the car: /clock, corridor scans and odometry. The
    lidar goes blind (NaN), then comes back; later the simulator restarts (its clock jumps
    back). Each is named in the stack's log and the car drives again after it (before,
    the clock jump left the car stopped for good, in silence)."""
    import math

    import numpy as np
    import rclpy
    from ackermann_msgs.msg import AckermannDriveStamped
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import LaserScan

    path = scenario_file(tmp_path, "restart", hardware={"use_sim_time": "auto"})
    log = tmp_path / "stack.log"
    rclpy.init()
    node = Node("test_car")
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    scan_pub = node.create_publisher(LaserScan, "/scan", 10)
    odom_pub = node.create_publisher(Odometry, "/odom", 10)
    drives: list[tuple[float, float]] = []  # (sim time, speed)
    car = {"t": 100.0, "x": 0.0, "blind": False}
    angles = -0.75 * math.pi + np.arange(812) * (1.5 * math.pi / 811)
    with np.errstate(divide="ignore"):
        corridor = np.minimum(np.abs(1.0 / np.sin(angles)), 25.0).astype(np.float32).tolist()

    def stamp() -> Time:
        return Time(sec=int(car["t"]), nanosec=int(car["t"] % 1.0 * 1e9))

    def on_drive(msg: AckermannDriveStamped) -> None:
        drives.append((car["t"], msg.drive.speed))

    def step() -> None:  # 100 Hz: the clock, odometry; a scan every 7th step (~14 Hz)
        car["t"] += 0.01
        speed = drives[-1][1] if drives else 0.0
        car["x"] += speed * 0.01
        clock_pub.publish(Clock(clock=stamp()))
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id = stamp(), "map"
        odom.pose.pose.position.x, odom.pose.pose.orientation.w = car["x"], 1.0
        odom.twist.twist.linear.x = float(speed)
        odom_pub.publish(odom)
        if round(car["t"] * 100) % 7 == 0:
            scan = LaserScan(angle_min=float(angles[0]), angle_max=float(angles[-1]),
                             angle_increment=float(angles[1] - angles[0]), range_min=0.05,
                             range_max=25.0)
            scan.header.stamp, scan.header.frame_id = stamp(), "laser"
            scan.ranges = [math.nan] * 812 if car["blind"] else corridor
            scan_pub.publish(scan)

    node.create_subscription(AckermannDriveStamped, "/drive", on_drive, 10)
    node.create_timer(0.01, step)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    stack = cli("run", str(path), "--hardware", "--no-record", log=log)

    def drove_after(t0: float, t1: float = math.inf) -> bool:
        return any(t0 < t < t1 and speed > 0.5 for t, speed in drives)

    try:
        wait_until(lambda: drove_after(0.0), 90, "the stack to drive")
        car["blind"] = True
        wait_until(lambda: "too few valid beams" in log.read_text(), 20, "the blind lidar line")
        blind_at = car["t"]
        time.sleep(0.5)
        assert all(speed == 0.0 for t, speed in drives if t > blind_at)
        car["blind"] = False
        back_at = car["t"]
        wait_until(lambda: drove_after(back_at), 20, "driving after the lidar came back")
        wait_until(lambda: "inputs usable again" in log.read_text(), 20, "the recovery line")
        car["t"] = 1.0  # the simulator restarts
        wait_until(lambda: "jumped back" in log.read_text(), 20, "the clock jump line")
        wait_until(lambda: drove_after(1.5, 50.0), 20, "driving after the clock jump")
    finally:
        code = stop(stack)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    text = log.read_text()
    assert code == 0, text
    assert "Traceback" not in text
    assert text.count("safety watchdog holds the car at zero speed: /scan refused: too few "
                      "valid beams") == 1
    assert "inputs usable again after scan too few valid beams" in text
    assert text.count("jumped back") == 1  # the switch to sim time at start is no jump
    assert "no /scan" not in text  # nor a scan timeout (the sim clock starts at 100 s)
