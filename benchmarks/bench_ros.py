"""ROS 2 over real DDS (loopback) against the same stack in-process.

1. **Scan-to-drive latency**: a scan with an obstacle 0.25 m ahead appears; how long until a
   zero-speed drive command comes back (AEB). The stack's node is the same
   ``hardware.node.StackNode`` both ways: over DDS it runs as ``sbamp-twin run --hardware``
   in its own process and this process is the car; in-process its timers are threads and
   its topics direct calls. The wait for the next 60 Hz control tick (0-16.7 ms) is in
   both, so the difference is what DDS and the rclpy executor add.
2. **Control jitter with the planner busy**: the spread of the intervals between drive
   commands (RRT* runs every 0.25 s on a worker thread of its own).
3. **Bridge real-time factor**: ``sbamp-twin bridge --rate R`` with ``run --hardware``
   attached; the sim seconds per wall second it achieved and the drive rate in sim time.

    python benchmarks/bench_ros.py [--trials 40] [--bridge-rate 4] [--bridge-duration 10]

DDS stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a domain of its own).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "straightaway.yaml"
CONTROL_HZ = 60.0


def car_inputs() -> tuple[Any, Any, Any]:
    """A real scan and odometry at the straightaway's start, and the same scan with an
    obstacle 0.25 m ahead of the lidar (+-15 deg): ~0.1 m from the bumper, inside AEB's
    0.4 s time-to-collision at any speed the test waits for (> 0.3 m/s)."""
    from dataclasses import replace

    from sbamp_twin.runtime.sim_runner import SimRun
    from sbamp_twin.scenario import load_scenario

    sim = SimRun(load_scenario(SCENARIO))
    scan, odom = sim.lidar.scan(0.0), sim.odometry.measure(0.0)
    angles = scan.angle_min + scan.angle_increment * np.arange(scan.ranges.size)
    blocked = scan.ranges.copy()
    blocked[np.abs(angles) < math.radians(15)] = 0.25
    return scan, odom, replace(scan, ranges=blocked)


def percentiles(x: list[float]) -> str:
    a = np.asarray(x) * 1e3
    return (f"p50 {np.percentile(a, 50):6.2f}  p95 {np.percentile(a, 95):6.2f}  "
            f"p99 {np.percentile(a, 99):6.2f} ms  (n={a.size})")


class Reaction:
    """Feeds scans/odometry at their rates (wall clock), flips in the obstacle scan at a
    random phase, and times the first zero-speed command after it."""

    def __init__(self, scan: Any, odom: Any, blocked: Any, publish: Any) -> None:
        self.scan, self.odom, self.blocked, self.publish = scan, odom, blocked, publish
        self.lock = threading.Lock()
        self.drive_times: list[float] = []
        self.speeds: list[float] = []
        self.block_t: float | None = None
        self.latencies: list[float] = []

    def on_drive(self, speed: float) -> None:
        now = time.perf_counter()
        with self.lock:
            self.drive_times.append(now)
            self.speeds.append(speed)
            if self.block_t is not None and speed == 0.0:
                self.latencies.append(now - self.block_t)
                self.block_t = None

    def run(self, trials: int, clock: Any) -> None:
        from dataclasses import replace

        rng = random.Random(0)
        t_end = time.perf_counter() + 600.0
        next_scan = next_odom = time.perf_counter()
        blocked_until = 0.0
        moving_since: float | None = None
        while len(self.latencies) < trials and time.perf_counter() < t_end:
            now = time.perf_counter()
            stamp = clock()
            if now >= next_odom:
                self.publish("odom", replace(self.odom, stamp=stamp))
                next_odom += 0.01
            if now >= next_scan:
                with self.lock:
                    moving = bool(self.speeds) and self.speeds[-1] > 0.3
                    waiting = self.block_t is not None
                if moving and moving_since is None:
                    moving_since = now
                if not moving:
                    moving_since = None
                block = (not waiting and moving_since is not None
                         and now - moving_since > 0.3 + rng.random() * 0.2)
                if block:
                    time.sleep(rng.random() / CONTROL_HZ)  # a random phase of the control tick
                    with self.lock:
                        self.block_t = time.perf_counter()
                    blocked_until = time.perf_counter() + 0.2
                scan = self.blocked if (block or now < blocked_until) else self.scan
                self.publish("scan", replace(scan, stamp=clock()))
                next_scan += 1.0 / 15.0
            time.sleep(0.0005)

    def jitter(self) -> list[float]:
        d = np.diff(np.asarray(self.drive_times))
        return list(np.abs(d - 1.0 / CONTROL_HZ))


def in_process(trials: int) -> Reaction:
    """StackNode with thread timers and direct-call topics (no DDS, no executor)."""
    from sbamp_twin.hardware.node import StackNode
    from sbamp_twin.hardware.run import build_hardware_stack, warm_up
    from sbamp_twin.ros import convert as cv
    from sbamp_twin.scenario import load_scenario
    from sbamp_twin.sim.tracks import load_track

    sc = load_scenario(SCENARIO)
    hw, config, stack = build_hardware_stack(sc)
    warm_up(config, load_track(sc.track))
    types = cv.RosbagsTypes()
    scan, odom, blocked = car_inputs()
    t0 = time.perf_counter()
    stop = threading.Event()
    reaction: Reaction

    class DirectRos:
        def __init__(self) -> None:
            self.subs: dict[str, Any] = {}

        def now(self) -> float:
            return time.perf_counter() - t0

        def subscribe(self, topic: str, type_name: str, callback: Any, qos: str) -> None:
            self.subs[topic] = callback

        def publisher(self, topic: str, type_name: str, qos: str = "reliable") -> Any:
            class Pub:
                def publish(self, msg: Any) -> None:
                    reaction.on_drive(float(msg.drive.speed))
            return Pub()

        def timer(self, period_s: float, callback: Any, group: str) -> None:
            def loop() -> None:
                nxt = time.perf_counter()
                while not stop.is_set():
                    nxt += period_s
                    callback()
                    time.sleep(max(0.0, nxt - time.perf_counter()))
            threading.Thread(target=loop, daemon=True).start()

        def log(self, level: str, text: str) -> None: ...

        def topic_types(self, topic: str) -> list[str]:
            return []

    ros = DirectRos()

    def publish(kind: str, msg: Any) -> None:
        if kind == "scan":
            ros.subs[hw.scan_topic](cv.scan_to_ros(types, msg))
        else:
            ros.subs[hw.odom_topic](cv.odometry_to_ros(types, msg))

    reaction = Reaction(scan, odom, blocked, publish)
    StackNode(ros, stack, hw, control_hz=config.control_hz,
              planner_period_s=config.planner_period_s, types=types)
    reaction.run(trials, ros.now)
    stop.set()
    return reaction


def over_dds(trials: int, tmp: Path) -> Reaction:
    """This process is the car; the stack is ``sbamp-twin run --hardware``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from sbamp_twin.ros import convert as cv
    from sbamp_twin.ros.build_msgs import ensure_ros_messages
    from sbamp_twin.ros.rclpy_adapter import RclpyInterface

    ensure_ros_messages()
    scan, odom, blocked = car_inputs()
    path = tmp / "bench.yaml"
    path.write_text(SCENARIO.read_text() + "\nhardware: {use_sim_time: 'off'}\n")
    stack = subprocess.Popen([sys.executable, "-m", "sbamp_twin.cli", "run", str(path),
                              "--hardware", "--no-record"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    ros = RclpyInterface("bench_car")
    types = cv.RclpyTypes()
    reaction = Reaction(scan, odom, blocked, None)
    ros.subscribe("/drive", cv.ACKERMANN_DRIVE_STAMPED,
                  lambda m: reaction.on_drive(float(m.drive.speed)), "reliable")
    pubs = {"scan": ros.publisher("/scan", cv.LASER_SCAN),
            "odom": ros.publisher("/odom", cv.ODOMETRY)}

    def publish(kind: str, msg: Any) -> None:
        conv = cv.scan_to_ros if kind == "scan" else cv.odometry_to_ros
        pubs[kind].publish(conv(types, msg))

    reaction.publish = publish
    executor = SingleThreadedExecutor()
    executor.add_node(ros.node)
    threading.Thread(target=executor.spin, daemon=True).start()
    try:
        deadline = time.monotonic() + 120
        while not reaction.drive_times and time.monotonic() < deadline:
            time.sleep(0.05)
        reaction.run(trials, ros.now)
    finally:
        stack.send_signal(signal.SIGINT)
        stack.wait(30)
        executor.shutdown()
        ros.node.destroy_node()
        rclpy.try_shutdown()
    return reaction


def bridge_rtf(rate: float, duration: float, tmp: Path) -> dict[str, Any]:
    path = tmp / "bridge.yaml"
    path.write_text(f"name: bench_bridge\ntrack: straightaway\nduration_s: {duration}\n"
                    "record: {rerun: false, mcap: false}\n")
    out = tmp / "bridge_out"
    log = open(tmp / "bridge.log", "w")
    bridge = subprocess.Popen([sys.executable, "-m", "sbamp_twin.cli", "bridge", str(path),
                               "--out", str(out), "--rate", str(rate)], stdout=log,
                              stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 120
    while "waiting for a node" not in (tmp / "bridge.log").read_text():
        if time.monotonic() > deadline or bridge.poll() is not None:
            raise RuntimeError((tmp / "bridge.log").read_text())
        time.sleep(0.1)
    stack = subprocess.Popen([sys.executable, "-m", "sbamp_twin.cli", "run", str(path),
                              "--hardware", "--no-record"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    bridge.wait(duration / rate * 4 + 120)
    stack.send_signal(signal.SIGINT)
    stack.wait(30)
    log.close()
    return json.loads((out / "metrics.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=40, help="obstacle appearances per arm")
    ap.add_argument("--bridge-rate", type=float, default=4.0, help="bridge --rate to try")
    ap.add_argument("--bridge-duration", type=float, default=10.0, help="sim seconds")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        print("scan-to-drive latency (obstacle scan -> first zero-speed command):")
        inproc = in_process(args.trials)
        print(f"  in-process  {percentiles(inproc.latencies)}")
        dds = over_dds(args.trials, tmp)
        print(f"  over DDS    {percentiles(dds.latencies)}")
        print("control period jitter |dt - 16.67 ms| with the planner running:")
        print(f"  in-process  {percentiles(inproc.jitter())}")
        print(f"  over DDS    {percentiles(dds.jitter())}")
        for rate in (1.0, args.bridge_rate):
            m = bridge_rtf(rate, args.bridge_duration, tmp)
            b = m["bridge"]
            print(f"bridge --rate {rate:g} with run --hardware attached: real-time factor "
                  f"{m['real_time_factor']}, drive {b['drive_rate_hz']} Hz (sim time), "
                  f"timeouts {len(b['drive_timeouts_s'])}, max lag {b['max_lag_s']} s")


if __name__ == "__main__":
    main()
