"""``sbamp-twin bridge SCENARIO``: step the twin in sim time and serve it as a ROS 2 car.

The world, sensors, disturbances, obstacles, metrics and recorders are those of
``runtime.sim_runner.SimRun`` (built from the same scenario, seeds and configs, so the
twin behaves exactly as in ``run``); only the stack is outside, reached over DDS through
``bridge.node.CarNode``. The loop publishes each sensor at its rate, ``/clock`` at
``hardware.bridge.clock_hz``, applies the latest drive command (zero speed after
``drive_timeout_s`` without one) and sleeps to keep sim time at ``rate`` x wall time
(when it falls behind, sim time slips: it never races to catch up). Between events the
world advances several physics steps in one call, looking at the drive topic at least
every ``DRIVE_POLL_S`` (2 ms).

Before the first step the car is held at t = 0 (``/clock`` published, ``/map`` and
``/tf_static`` latched) until a node publishes the drive topic, at most
``hardware.bridge.wait_for_drive_s`` wall seconds, so a stack that starts after the
bridge sees the whole run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sbamp_twin.bridge.node import CarNode
from sbamp_twin.bridge.track_map import track_grid
from sbamp_twin.errors import UserInputError
from sbamp_twin.interrupts import sigterm_as_interrupt
from sbamp_twin.messages import ControllerState, DriveCommand, Pose2D
from sbamp_twin.outputs import check_out_dir, make_out_dir
from sbamp_twin.recording.base import NullRecorder
from sbamp_twin.recording.factory import open_recorders
from sbamp_twin.ros.config import hardware_config
from sbamp_twin.ros.convert import RclpyTypes
from sbamp_twin.ros.rclpy_adapter import RclpyInterface, require_ros_messages
from sbamp_twin.runtime.scheduler import Periodic
from sbamp_twin.runtime.sim_runner import SimRun, recording_choice, write_outputs
from sbamp_twin.scenario import load_scenario

STANDSTILL_MPS = 0.02  # |speed| below this counts as standing still
# Behind the wall-clock schedule by more than this, sim time slips instead of racing to
# catch up: a burst of sim time would age every command of a real-time stack at once and
# look like a dead stack to the drive timeout (the run goes on at a lower real-time factor).
SLIP_AFTER_S = 0.005
DRIVE_POLL_S = 0.002  # physics steps between looks at the drive topic, at most


def run_bridge(
    scenario: Any,
    out: Path | None,
    *,
    rate: float = 1.0,
    record: bool | None = None,
    progress: Callable[[float], None] | None = None,
    on_ready: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Run the scenario as a ROS 2 car until its end (or Ctrl-C); returns the metrics.

    ``record`` as in ``run_scenario`` (None: the scenario's ``record:`` section).
    ``on_ready`` is called once the car's topics are up, before it waits for a stack.
    """

    if isinstance(scenario, str | Path):
        path = Path(scenario)
        if not path.is_file():
            raise UserInputError(f"scenario file not found: {path}")
        require_ros_messages()

        scenario = load_scenario(path)
    else:
        require_ros_messages()
    if not (math.isfinite(rate) and rate > 0):
        raise UserInputError(f"--rate must be a positive number, got {rate}")
    hw = hardware_config(scenario.hardware, scenario.source or "<scenario>")


    rerun = mcap = False
    if out is not None:
        out = check_out_dir(out)
        rerun, mcap = recording_choice(scenario, record)
    sim = SimRun(scenario, None, record_fields=False)
    recorder: Any = NullRecorder()
    if out is not None:
        make_out_dir(out)
        if rerun or mcap:
            recorder = open_recorders(out, rerun=rerun, mcap=mcap,
                                      every_n=scenario.record.every_n)
    sim.recorder = recorder
    car = sim.config.car
    ros = RclpyInterface(hw.bridge.node_name, qos_depth=hw.qos_depth)
    node = CarNode(ros, hw, RclpyTypes(), laser_offset=Pose2D(car.lidar_x, 0.0, 0.0),
                   laser_z=car.lidar_z)
    loop = BridgeLoop(sim, node, rate=rate, progress=progress)
    try:
        with sigterm_as_interrupt():  # SIGTERM stops the car like Ctrl-C
            ros.spin_in_background()
            node.publish_static(track_grid(sim.track.walls, sim.track.bounds))
            if on_ready is not None:
                on_ready()
            loop.wait_for_stack(hw.bridge.wait_for_drive_s)
            try:
                loop.run()
            except KeyboardInterrupt:
                loop.interrupted = True
    finally:
        sim.recorder.close()
        ros.close()
    metrics = loop.summary()
    if out is not None:
        write_outputs(sim, out, metrics, recorded=(rerun, mcap))
    return metrics


class BridgeLoop:
    """SimRun's loop with the stack replaced by the drive topic (see the module doc)."""

    def __init__(self, sim: Any, node: Any, *, rate: float,
                 progress: Callable[[float], None] | None = None) -> None:
        self.sim, self.node, self.rate, self.progress = sim, node, rate, progress
        dt = self.dt = sim.dt
        bridge = node.config.bridge
        self.clocks = {
            "odom": Periodic(1.0 / sim.odometry.config.rate_hz, dt),
            "scan": Periodic(1.0 / sim.lidar.config.rate_hz, dt),
            "clearance": Periodic(1.0 / sim.scenario.rates.clearance_hz, dt),
            "clock": Periodic(1.0 / bridge.clock_hz, dt),
        }
        self.poll_ticks = max(1, round(DRIVE_POLL_S / dt))
        self.scan_stop_at = bridge.scan_stop_at_s
        self.tick = 0
        self.wall_s = 0.0
        self.interrupted = False
        self.last_scan_s: float | None = None
        self.stop_command_s: float | None = None  # first zero-speed command after scan stop
        self.stop_stamp_s: float | None = None  # ... its header stamp (the stack's decision)
        self.standstill_s: float | None = None  # car standing after scan stop
        self.max_lag_s = 0.0  # the longest the loop fell behind its wall-clock schedule
        self.slip_s = 0.0  # wall time given up to such stalls (sim time did not race)
        self._anchor = 0.0  # wall time of sim time 0 on the schedule, moved by slips
        self._applied: DriveCommand | None = None

    def wait_for_stack(self, timeout_s: float) -> bool:
        """Hold at t = 0, publishing /clock, until a node publishes the drive topic."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.node.has_stack():
                return True
            self.node.publish_clock(0.0)
            time.sleep(0.05)
        return self.node.has_stack()

    def run(self) -> None:
        sim, node, dt = self.sim, self.node, self.dt
        end_tick = round(sim.scenario.duration_s / dt)
        queue = list(sim.schedule)
        collisions_seen = sim.world.collision_count
        sim.recorder.begin(sim._scene())
        wall0: float | None = None  # set after the first step (its one-off setup costs)
        start = time.perf_counter()
        try:
            while self.tick < end_tick:
                t = self.tick * dt
                node.sim_time = t
                sim.recorder.set_time(t, self.tick)
                self._step_inputs(t, queue)
                if self.clocks["clock"].due(self.tick):
                    node.publish_clock(t)
                    self.clocks["clock"].advance(self.tick)
                self._apply_drive(t)
                node.watch(t)
                if sim._reached_end():
                    node.publish_event(f"end of track at t={t:.3f} s")
                    break
                # Advance to the next event (sensors, /clock, disturbances, drive poll).
                nxt = [c.next_tick for c in self.clocks.values()]
                nxt += [self.tick + self.poll_ticks, end_tick]
                if queue:
                    nxt.append(round(queue[0].at / dt))
                n = max(1, min(nxt) - self.tick)
                sim.world.step(n)
                self.tick += n
                while collisions_seen < sim.world.collision_count:
                    collisions_seen += 1
                    tc = self.tick * dt
                    sim.metrics.on_collision(tc)
                    sim.recorder.log_event("collision", f"collision at t={tc:.3f} s")
                    node.publish_event(f"collision at t={tc:.3f} s")
                if self.progress is not None:
                    self.progress(self.tick * dt)
                if wall0 is None:
                    wall0 = time.perf_counter() - self.tick * dt / self.rate
                    self._anchor = wall0
                self._pace()
        finally:
            # from the end of the first step: its one-off setup is not the loop's pace
            self.wall_s = time.perf_counter() - (start if wall0 is None else wall0)

    # -- pieces ---------------------------------------------------------------------------
    def _step_inputs(self, t: float, queue: list[Any]) -> None:
        sim, node, tick = self.sim, self.node, self.tick
        pending = list(queue)
        # No planner runs here, so "before_planning_cycle" disturbances happen at their time.
        teleported = sim._apply_disturbances(queue, t, True)
        for item in pending[: len(pending) - len(queue)]:
            node.publish_event(f"disturbance {type(item.spec).__name__} at t={t:.3f} s")
        clocks = self.clocks
        if clocks["odom"].due(tick) or teleported:
            odom = sim.odometry.measure(t)
            node.publish_odometry(odom)
            pose = sim.world.pose()
            sim.metrics.on_pose(t, pose)
            sim.trajectory.append((t, pose.x, pose.y, pose.theta, sim.world.speed))
            sim.recorder.log_odometry(odom)
            sim.recorder.log_truth(pose, sim.world.speed, sim.world.steering_angle)
            clocks["odom"].advance(tick)
        if clocks["scan"].due(tick):
            if self.scan_stop_at is None or t < self.scan_stop_at:
                scan = sim.lidar.scan(t)
                node.publish_scan(scan)
                sim.recorder.log_scan(scan, sim.world.laser_pose())
                self.last_scan_s = t
            clocks["scan"].advance(tick)
        if clocks["clearance"].due(tick):
            clearance = sim.world.clearance()
            sim.metrics.on_clearance(clearance)
            sim.recorder.log_scalars({"clearance_m": clearance})
            clocks["clearance"].advance(tick)

    def _apply_drive(self, t: float) -> None:
        sim = self.sim
        command, fresh = self.node.command(t, sim.world.setpoints[1])
        if command is not self._applied:
            if fresh:  # a new message: what the stack decided, as run records it
                state = ControllerState(command.stamp, "external", command.speed != 0.0)
                sim.metrics.on_command(sim.world.pose(), command, state)
                sim.recorder.log_command(command, state)
                sim.world.apply(command)
            elif self._applied is None or self._applied.speed != 0.0:
                sim.world.apply(command)
            self._applied = command
        stop_at = self.scan_stop_at
        if stop_at is not None and self.last_scan_s is not None and t >= stop_at:
            # the stack's own stop (not this bridge's drive timeout)
            if self.stop_command_s is None and fresh and command.speed == 0.0:
                self.stop_command_s = t
                self.stop_stamp_s = command.stamp
            if self.standstill_s is None and abs(sim.world.speed) < STANDSTILL_MPS:
                self.standstill_s = t

    def _pace(self) -> None:
        ahead = self.tick * self.dt / self.rate - (time.perf_counter() - self._anchor)
        if ahead > 0.0005:
            time.sleep(ahead)
        elif -ahead > SLIP_AFTER_S:
            self._anchor -= ahead  # see SLIP_AFTER_S
            self.slip_s -= ahead
            self.max_lag_s = max(self.max_lag_s, -ahead)

    def summary(self) -> dict[str, Any]:
        duration = self.tick * self.dt
        m = self.sim._summary(duration, self.wall_s, self.tick)
        link = self.node.link
        m["safety_interventions"] = None  # the stack (and its safety layer) is the other side
        m["bridge"] = {
            "rate": self.rate,
            "interrupted": self.interrupted,
            "drive_messages": link.received,
            "drive_rate_hz": _round(link.rate_hz()),
            "drive_timeouts_s": [round(t, 4) for t in link.timeouts],
            "last_scan_s": _round(self.last_scan_s),
            "scan_stop_at_s": self.scan_stop_at,
            "stop_command_s": _round(self.stop_command_s),
            "stop_command_stamp_s": _round(self.stop_stamp_s),
            "standstill_s": _round(self.standstill_s),
            "max_lag_s": round(self.max_lag_s, 4),
            "slip_s": round(self.slip_s, 4),
        }
        return m


def _round(x: float | None) -> float | None:
    return None if x is None else round(float(x), 4)


__all__ = ["BridgeLoop", "run_bridge"]
