"""The twin as a ROS 2 car, end to end over real DDS (loopback, this session's domain).

Each test starts ``sbamp-twin bridge`` in its own process, and the stack either as a second
process (``sbamp-twin run --hardware``) or as a foreign F1TENTH-style node written here.
DDS timing is not deterministic: the assertions are bounds, each with its reason.
"""

from __future__ import annotations

import math
import signal
import threading
from pathlib import Path
from typing import Any

import pytest

from tests.bridge.ros_procs import cli, metrics, scenario_file, start_pair, stop, wait, wait_until

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("ros_messages")]

CONTROL_PERIOD_S = 1.0 / 60.0


def _log(path: Path) -> str:
    return path.read_text()[-3000:] if path.exists() else "(no log)"




def test_bridge_and_run_hardware_drive_the_straightaway_like_an_in_process_run(
    tmp_path: Path,
) -> None:
    from sbamp_twin.runtime.sim_runner import run_scenario
    from sbamp_twin.scenario import load_scenario

    # The straightaway scenario (teleport at 8 s, a box at 14 s), long enough to reach the end.
    sc = load_scenario(Path("scenarios/straightaway.yaml")).with_overrides(duration_s=45.0)
    ref = run_scenario(sc, None, record=False).metrics  # also warms the compiled kernels
    path = scenario_file(tmp_path, "straight_ros", duration_s=45.0,
                         disturbances=[d.model_dump() for d in sc.disturbances])
    car_out, stack_out = tmp_path / "car", tmp_path / "stack"
    # At half real time (sim time for both: the stack follows the bridge's /clock), so a
    # loaded shared 2-core machine cannot starve the stack; the 1x runs are the tests below.
    bridge, stack = start_pair(tmp_path, path, car_out, "--out", str(stack_out),
                               bridge_args=("--rate", "0.5"))
    try:
        assert wait(bridge, 240) == 0, _log(tmp_path / "bridge.log")
    finally:
        assert stop(stack) == 0, _log(tmp_path / "stack.log")
    m = metrics(car_out)
    b = m["bridge"]
    # Every assertion below names the numbers of both runs: the test runs in real time,
    # and a failure seen once in a full suite should say what moved.
    seen = {k: (m.get(k), ref.get(k)) for k in
            ("duration_s", "distance_m", "progress_m", "collisions", "min_clearance_m")}
    seen["bridge"] = b
    assert m["collisions"] == 0 and ref["collisions"] == 0, seen
    # The car reaches the end (a run stops 0.25 m before it), as in-process.
    assert m["progress_m"] >= 39.0 and ref["progress_m"] >= 39.0, seen
    # Commands at the control rate: >= 55 Hz on a loaded 2-core machine (a 60 Hz timer on
    # /clock at 100 Hz: the mean rate holds, single periods jitter by one clock step).
    assert b["drive_rate_hz"] >= 55.0, seen
    # A stack process stalled for 0.2 s (a loaded machine, a long compiled RRT* call holding
    # the GIL) gets a zero-speed command from the bridge, as ackermann_mux does on the car:
    # a few may happen; the run above still reaches the end without a collision.
    assert len(b["drive_timeouts_s"]) <= 3, seen
    # Against the in-process run: same scenario, seeds and stack; over DDS the stack starts
    # a few hundred ms into discovery, the teleport lands at its time (in-process: at the
    # next planning cycle) and plans arrive with real latency: ~1 s of difference at most.
    assert m["duration_s"] == pytest.approx(ref["duration_s"], abs=2.0), seen
    assert m["distance_m"] == pytest.approx(ref["distance_m"], rel=0.1), seen
    assert m["min_clearance_m"] > 0.05, seen
    assert (stack_out / "run.mcap").stat().st_size > 0  # the stack's own inputs/outputs
    events = (tmp_path / "bridge.log").read_text()
    assert "disturbance Teleport at t=8.000 s" in events
    assert "disturbance SpawnObstacle at t=14.000 s" in events


def test_scan_stop_stops_the_car_within_the_watchdog_timeout_plus_one_control_period(
    tmp_path: Path,
) -> None:
    path = scenario_file(tmp_path, "scan_stop", duration_s=8.0,
                         hardware={"bridge": {"scan_stop_at_s": 5.0}},
                         record={"rerun": True, "mcap": True, "every_n": 1})
    car_out = tmp_path / "car"
    # At half real time, as the first test: the bound is in sim time, and a loaded shared
    # machine can stall a process for 0.2 s of wall time.
    bridge, stack = start_pair(tmp_path, path, car_out, bridge_args=("--rate", "0.5"))
    try:
        assert wait(bridge, 90) == 0, _log(tmp_path / "bridge.log")
    finally:
        stop(stack)
    b = metrics(car_out)["bridge"]
    assert b["last_scan_s"] < 5.0 and b["stop_command_s"] is not None, b
    # safety.stale_timeout_s is 0.1: the first control step past it decides zero speed,
    # stamped with the stack's clock, which is the bridge's /clock (10 ms steps): the
    # bound is the timeout + one control period + one clock step, in the bridge's sim time.
    assert b["stop_command_stamp_s"] - b["last_scan_s"] <= 0.1 + CONTROL_PERIOD_S + 0.0101, b
    # The car applies it on arrival: loopback DDS takes well under a ms on a quiet
    # machine, but a loaded 2-core one delays a process by tens of ms (sim time runs on).
    assert b["stop_command_s"] - b["stop_command_stamp_s"] <= 0.1, b
    assert b["standstill_s"] is not None and b["standstill_s"] < 8.0, b
    assert "Traceback" not in (tmp_path / "stack.log").read_text()
    for name in ("metrics.json", "recording.rrd", "run.mcap"):  # as `run` writes them
        assert (car_out / name).stat().st_size > 0, name


def test_killing_the_stack_process_stops_the_car_by_the_drive_timeout(tmp_path: Path) -> None:
    import rclpy
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    path = scenario_file(tmp_path, "stack_kill", duration_s=9.0)
    car_out = tmp_path / "car"
    bridge, stack = start_pair(tmp_path, path, car_out)
    rclpy.init()
    node = Node("test_clock_watch")
    now = [0.0]

    def on_clock(msg: Any) -> None:
        now[0] = msg.clock.sec + msg.clock.nanosec * 1e-9

    node.create_subscription(Clock, "/clock", on_clock, 10)
    try:
        wait_until(lambda: rclpy.spin_once(node, timeout_sec=0.05) or now[0] >= 5.0, 60,
                   "sim time 5 s")
        stop(stack, signal.SIGKILL)  # no goodbye: only the bridge's timeout can stop the car
        assert wait(bridge, 60) == 0, _log(tmp_path / "bridge.log")
    finally:
        stop(stack)
        node.destroy_node()
        rclpy.try_shutdown()
    m = metrics(car_out)
    timeouts = m["bridge"]["drive_timeouts_s"]
    assert len(timeouts) == 1 and 5.0 < timeouts[0] < 6.0, m["bridge"]
    assert "drive timeout: no /drive for 0.2 s" in (tmp_path / "bridge.log").read_text()
    assert m["progress_m"] < 7.0  # stopped near where the stack died, not at the end


class FollowTheMiddle:
    """A foreign F1TENTH-style node (rclpy only, nothing of sbamp-twin): subscribe /scan,
    steer toward the middle between the walls, publish /drive; default QoS depth 10."""

    def __init__(self) -> None:
        from ackermann_msgs.msg import AckermannDriveStamped
        from rclpy.node import Node
        from sensor_msgs.msg import LaserScan

        self.node = Node("follow_the_middle")
        self.msg_type = AckermannDriveStamped
        self.pub = self.node.create_publisher(AckermannDriveStamped, "/drive", 10)
        self.node.create_subscription(LaserScan, "/scan", self.on_scan, 10)
        self.scans = 0

    @staticmethod
    def range_at(msg: Any, angle: float) -> float:
        r = msg.ranges[round((angle - msg.angle_min) / msg.angle_increment)]
        return r if math.isfinite(r) else msg.range_max

    def on_scan(self, msg: Any) -> None:
        self.scans += 1
        left, right = self.range_at(msg, math.pi / 2), self.range_at(msg, -math.pi / 2)
        drive = self.msg_type()
        drive.header.stamp = self.node.get_clock().now().to_msg()
        drive.drive.steering_angle = max(-0.4, min(0.4, 0.4 * (left - right)))
        drive.drive.speed = 1.0 if self.range_at(msg, 0.0) > 1.0 else 0.0
        self.pub.publish(drive)


def test_a_foreign_f1tenth_node_drives_the_bridge_without_a_collision(tmp_path: Path) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    # The node answers each 15 Hz scan (67 ms apart): within ackermann_mux's 0.2 s timeout.
    path = scenario_file(tmp_path, "foreign", duration_s=10.0)
    car_out = tmp_path / "car"
    bridge = cli("bridge", str(path), "--out", str(car_out), log=tmp_path / "bridge.log")
    rclpy.init()
    driver = FollowTheMiddle()
    executor = SingleThreadedExecutor()
    executor.add_node(driver.node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        assert wait(bridge, 60) == 0, _log(tmp_path / "bridge.log")
    finally:
        executor.shutdown()
        driver.node.destroy_node()
        rclpy.try_shutdown()
    m = metrics(car_out)
    assert driver.scans > 100  # 15 Hz for ~10 s, over a reliable depth-10 subscription
    assert m["collisions"] == 0
    assert m["progress_m"] > 7.0, m  # ~1 m/s for most of 10 s
