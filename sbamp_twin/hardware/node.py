"""The ROS 2 node's logic: the Stack on the car, behind a small ``RosInterface``.

``StackNode`` subscribes the scan and odometry topics, feeds the Stack, runs control on a
timer and publishes ``ackermann_msgs/AckermannDriveStamped`` on ``/drive`` (the
navigation input of ackermann_mux on f1tenth_system). Planning runs on its own timer in
its own callback group, so a slow RRT* cycle never delays a control tick.

Locking: the node holds ``_lock`` only around the Stack's short calls (``on_scan``,
``on_odometry``, ``control``, ``plan_request``, ``on_plan``); ``run_planner`` (the long
compute) runs without it. Control therefore waits at most for one short call, never for
a planning cycle. ROS message conversion happens outside the lock too.

Nothing here imports rclpy: ``rclpy_adapter.RclpyInterface`` implements ``RosInterface``
on the car, and the tests implement it with a fake clock and fake topics.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal, Protocol

from sbamp_twin.errors import UserInputError
from sbamp_twin.hardware.config import HardwareConfig
from sbamp_twin.hardware.convert import (
    ACKERMANN_DRIVE_STAMPED,
    LASER_SCAN,
    ODOMETRY,
    MessageTypes,
    drive_to_ros,
    odometry_from_ros,
    scan_from_ros,
)
from sbamp_twin.messages import ControllerState, DriveCommand, Odometry, PlanResult, Scan

QoS = Literal["sensor", "reliable"]
Group = Literal["control", "planner"]
LogLevel = Literal["debug", "info", "warn", "error"]

MIN_CONTROL_HZ = 60.0  # the paper's control rate; the DS controller relies on it


class Publisher(Protocol):
    def publish(self, msg: Any) -> None: ...


class RosInterface(Protocol):
    """What the node needs from ROS; ``RclpyInterface`` implements it with rclpy."""

    def now(self) -> float:
        """The node's clock (ROS time), in seconds."""
        ...

    def subscribe(
        self, topic: str, msg_type_name: str, callback: Callable[[Any], None], qos: QoS
    ) -> None: ...

    def publisher(self, topic: str, msg_type_name: str) -> Publisher: ...

    def timer(self, period_s: float, callback: Callable[[], None], group: Group) -> None:
        """Call ``callback`` every ``period_s``; each group runs on its own thread and a
        group's callbacks never overlap each other."""
        ...

    def log(self, level: LogLevel, text: str) -> None: ...


class StackLike(Protocol):
    """The part of ``runtime.stack.Stack`` the node uses."""

    def on_scan(self, scan: Scan) -> None: ...
    def on_odometry(self, odom: Odometry) -> None: ...
    def plan_request(self, t: float) -> Any | None: ...
    def run_planner(self, request: Any) -> PlanResult: ...
    def on_plan(self, result: PlanResult) -> None: ...
    def control(self, t: float) -> tuple[DriveCommand, ControllerState]: ...


@dataclass
class NodeStats:
    """Counters for the status log and the final summary."""

    scans: int = 0
    odometry: int = 0
    control_steps: int = 0
    control_errors: int = 0
    planner_cycles: int = 0
    plans_solved: int = 0
    planner_busy_skips: int = 0
    planner_errors: int = 0
    last_plan_status: str = "none"
    last_plan_compute_s: float = math.nan
    drives_published: int = 0


class StackNode:
    """Hosts a Stack on the car: topics in, drive commands out, planning off the control path."""

    def __init__(
        self,
        ros: RosInterface,
        stack: StackLike,
        config: HardwareConfig,
        *,
        control_hz: float,
        planner_period_s: float,
        types: MessageTypes,
    ) -> None:
        if control_hz < MIN_CONTROL_HZ:
            raise UserInputError(
                f"rates.control_hz is {control_hz:g}: the car needs >= {MIN_CONTROL_HZ:g} Hz "
                "(the DS controller's rate in the paper)"
            )
        if not planner_period_s > 1.0 / control_hz:
            raise UserInputError("rates.planner_period_s must be longer than the control period")
        self.ros, self.stack, self.config, self.types = ros, stack, config, types
        self.control_period_s = 1.0 / control_hz
        self.planner_period_s = planner_period_s
        self.stats = NodeStats()
        self._lock = threading.Lock()  # around the Stack's short calls only
        self._planning = threading.Lock()  # held while a planning cycle runs
        self._shut_down = False
        self._last_status_t: float | None = None
        self._last_error_log_t = -math.inf

        self._drive = ros.publisher(config.drive_topic, ACKERMANN_DRIVE_STAMPED)
        ros.subscribe(config.scan_topic, LASER_SCAN, self.on_scan_message, "sensor")
        ros.subscribe(config.odom_topic, ODOMETRY, self.on_odometry_message, "sensor")
        ros.timer(self.control_period_s, self.control_step, "control")
        ros.timer(planner_period_s, self.planner_step, "planner")
        ros.log(
            "info",
            f"sbamp-twin: {config.scan_topic} + {config.odom_topic} -> {config.drive_topic}, "
            f"control {control_hz:g} Hz, planner every {planner_period_s:g} s",
        )

    # -- inputs ---------------------------------------------------------------------------
    def on_scan_message(self, msg: Any) -> None:
        scan = scan_from_ros(msg)
        if self.config.stamp_source == "receive":
            scan = replace(scan, stamp=self.ros.now())
        with self._lock:
            self.stack.on_scan(scan)
            self.stats.scans += 1

    def on_odometry_message(self, msg: Any) -> None:
        odom = odometry_from_ros(msg)
        if self.config.stamp_source == "receive":
            odom = replace(odom, stamp=self.ros.now())
        with self._lock:
            self.stack.on_odometry(odom)
            self.stats.odometry += 1

    # -- control --------------------------------------------------------------------------
    def control_step(self) -> None:
        """One control tick: Stack.control (controller + safety layer) -> /drive."""
        if self._shut_down:
            return
        t = self.ros.now()
        try:
            with self._lock:
                command, _state = self.stack.control(t)
                self.stats.control_steps += 1
        except Exception as exc:  # never leave the car driving on a broken stack
            self.stats.control_errors += 1
            command = DriveCommand(t, 0.0, 0.0)
            self._log_error(t, f"control step failed, sending a stop: {exc!r}")
        self._publish(command)
        self._maybe_log_status(t)

    # -- planning -------------------------------------------------------------------------
    def planner_step(self) -> None:
        """One planning cycle: snapshot under the lock, compute without it, deliver."""
        if self._shut_down:
            return
        if not self._planning.acquire(blocking=False):
            # A cycle is still running (only if the executor overlaps this callback).
            self.stats.planner_busy_skips += 1
            return
        try:
            t = self.ros.now()
            with self._lock:
                request = self.stack.plan_request(t)
            if request is None:
                return  # no odometry yet
            result = self.stack.run_planner(request)  # long: no lock held
            with self._lock:
                self.stack.on_plan(result)
            self.stats.planner_cycles += 1
            self.stats.plans_solved += int(result.solved)
            self.stats.last_plan_status = result.status
            self.stats.last_plan_compute_s = result.compute_time_s
        except Exception as exc:  # control keeps tracking the last plan
            self.stats.planner_errors += 1
            self._log_error(self.ros.now(), f"planning cycle failed: {exc!r}")
        finally:
            self._planning.release()

    # -- shutdown -------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Stop publishing control and send one zero-speed command (idempotent)."""
        if self._shut_down:
            return
        self._shut_down = True
        t = self.ros.now()
        self._publish(DriveCommand(t, 0.0, 0.0))
        self.ros.log("info", f"sbamp-twin stopped: sent a zero-speed command. {self.status()}")

    def status(self) -> str:
        s = self.stats
        text = (
            f"control steps {s.control_steps} (errors {s.control_errors}), "
            f"plans {s.planner_cycles} ({s.plans_solved} solved, last {s.last_plan_status}, "
            f"{s.last_plan_compute_s:.3f} s), scans {s.scans}, odometry {s.odometry}"
        )
        safety = getattr(self.stack, "safety", None)
        if safety is not None and hasattr(safety, "episodes"):
            text += f", safety episodes {dict(safety.episodes)}"
        return text

    # -- internals ------------------------------------------------------------------------
    def _publish(self, command: DriveCommand) -> None:
        self._drive.publish(drive_to_ros(self.types, command, self.config.drive_frame_id))
        self.stats.drives_published += 1

    def _maybe_log_status(self, t: float) -> None:
        if self._last_status_t is None:
            self._last_status_t = t
        elif t - self._last_status_t >= self.config.status_period_s:
            self._last_status_t = t
            self.ros.log("info", self.status())

    def _log_error(self, t: float, text: str) -> None:
        # At most one error line per second: a failing 60 Hz loop must not flood the log.
        if t - self._last_error_log_t >= 1.0:
            self._last_error_log_t = t
            self.ros.log("error", text)
