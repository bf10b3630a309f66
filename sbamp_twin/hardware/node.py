"""The ROS 2 node's logic: the Stack on the car, behind a small ``RosInterface``.

``StackNode`` subscribes the scan and odometry topics, feeds the Stack, runs control on a
timer and publishes ``ackermann_msgs/AckermannDriveStamped`` on ``/drive`` (the
navigation input of ackermann_mux on f1tenth_system). Planning runs on its own timer in
the "planner" group (on the car: a thread of its own), so a slow RRT* cycle never delays a
control tick.

Locking: the Stack guards itself (``runtime.stack``: what control reads sits behind one
short lock; mapping, the collision map and the SEDS fits run outside it), so the node
calls it from its three threads without a lock of its own and a control step never waits
for a scan being fused or a plan being fitted. The node's ``_record_lock`` only serialises
the recorder and the input bookkeeping. ROS message conversion happens outside any lock.

Nothing here imports rclpy: ``ros.rclpy_adapter.RclpyInterface`` implements
``RosInterface`` on the car, and the tests implement it with a fake clock and fake topics.
Its mirror image is ``bridge.node.CarNode`` (the twin as a car); ``ros.topics`` is the
table both follow. A recorder (run.mcap) sees the inputs and outputs under the lock.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal, Protocol

from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import ControllerState, DriveCommand, Odometry, PlanResult, Pose2D, Scan
from sbamp_twin.recording.base import NullRecorder, Recorder
from sbamp_twin.ros.config import HardwareConfig
from sbamp_twin.ros.convert import (
    ACKERMANN_DRIVE_STAMPED,
    LASER_SCAN,
    ODOMETRY,
    MessageTypes,
    drive_to_ros,
    odometry_from_ros,
    scan_from_ros,
)

QoS = Literal["sensor", "reliable"]
Group = Literal["control", "planner"]
LogLevel = Literal["debug", "info", "warn", "error"]

MIN_CONTROL_HZ = 60.0  # the paper's control rate; the DS controller relies on it
WATCH_PERIOD_S = 0.5  # how often the inputs and the graph are checked
# The watchdog's reasons for a missing scan: the no-scan warning names them when no scan
# arrives at all (the hold line only when scans arrive with stale stamps).
_MISSING_SCAN = ("no_scan_yet", "scan_timeout")
# The clock this far behind the last control step was restarted (a simulator restarted, a
# bag played in a loop with --clock), not jittering: the stack starts over.
CLOCK_JUMP_BACK_S = 0.5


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

    def publisher(
        self, topic: str, msg_type_name: str, qos: str = "reliable"
    ) -> Publisher:
        """A publisher; qos "reliable" or "latched" (reliable + transient local)."""
        ...

    def timer(self, period_s: float, callback: Callable[[], None], group: Group) -> None:
        """Call ``callback`` every ``period_s``. A group's callbacks never overlap each
        other, and "planner" ones run on a thread of their own, so they never delay
        "control" ones (or the subscriptions')."""
        ...

    def log(self, level: LogLevel, text: str) -> None: ...

    def topic_types(self, topic: str) -> list[str]:
        """The types the ROS graph knows for ``topic`` (empty when nobody uses it)."""
        ...


class StackLike(Protocol):
    """The part of ``runtime.stack.Stack`` the node uses. The node calls it from its
    sensor, control and planner threads, so it guards its own state (as Stack does)."""

    def on_scan(self, scan: Scan) -> None: ...
    def on_odometry(self, odom: Odometry) -> None: ...
    def plan_request(self, t: float) -> Any | None: ...
    def run_planner(self, request: Any) -> PlanResult: ...
    def on_plan(self, result: PlanResult) -> None: ...
    def control(self, t: float) -> tuple[DriveCommand, ControllerState]: ...
    def restart(self) -> None: ...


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
    input_warnings: int = 0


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
        recorder: Recorder | None = None,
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
        self._record_lock = threading.Lock()  # the recorder and input bookkeeping
        self._planning = threading.Lock()  # held while a planning cycle runs
        self._shut_down = False
        self._last_status_t: float | None = None
        self._last_error_log_t = -math.inf
        # inputs: when each last arrived (node clock), and the problems already reported
        self.recorder: Recorder = recorder or NullRecorder()
        # the first control tick's time: on use_sim_time the clock reads 0 until /clock
        self._started_t: float | None = None
        self._last_watch_t = -math.inf
        self._reported: set[str] = set()
        self._pose: Any = None  # latest odometry pose, for the recorder's laser pose
        # per input ("scan", "odometry"): when the last arrived, and its stamp's lag behind
        # the node clock; the watchdog reason seen at the last watch, and the one reported
        self._arrived: dict[str, float] = {}
        self._lag: dict[str, float] = {}
        self._fault_seen: str | None = None
        self._fault_reported: str | None = None
        self._last_control_t: float | None = None
        self._epoch = 0  # counts clock restarts: a plan begun before one is dropped
        self._odom_frame = ""  # the frame of the latest odometry, for the off-map warning
        self._clock_switched = False  # see clock_switched

        self._drive = ros.publisher(config.drive_topic, ACKERMANN_DRIVE_STAMPED)
        ros.subscribe(config.scan_topic, LASER_SCAN, self.on_scan_message, "sensor")
        ros.subscribe(config.odom_topic, ODOMETRY, self.on_odometry_message, "sensor")
        ros.timer(self.control_period_s, self.control_step, "control")
        ros.timer(planner_period_s, self.planner_step, "planner")
        self._expected = {config.scan_topic: LASER_SCAN, config.odom_topic: ODOMETRY,
                          config.drive_topic: ACKERMANN_DRIVE_STAMPED}
        ros.log(
            "info",
            f"sbamp-twin: {config.scan_topic} + {config.odom_topic} -> {config.drive_topic}, "
            f"control {control_hz:g} Hz, planner every {planner_period_s:g} s",
        )

    # -- inputs ---------------------------------------------------------------------------
    def on_scan_message(self, msg: Any) -> None:
        try:
            self._take_scan(msg)
        except Exception as exc:  # a raise would end the executor's thread: control too
            self._log_error(self.ros.now(), f"{self.config.scan_topic} message failed: {exc!r}")

    def on_odometry_message(self, msg: Any) -> None:
        try:
            self._take_odometry(msg)
        except Exception as exc:  # as for scans; the watchdog stops the car without them
            self._log_error(self.ros.now(), f"{self.config.odom_topic} message failed: {exc!r}")

    def _take_scan(self, msg: Any) -> None:
        scan = scan_from_ros(msg)
        now = self.ros.now()
        lag = now - scan.stamp
        if self.config.stamp_source == "receive":
            scan = replace(scan, stamp=now)
        self.stack.on_scan(scan)
        with self._record_lock:
            self.stats.scans += 1
            self._arrived["scan"], self._lag["scan"] = now, lag
            if "no_scan" in self._reported:
                self._reported.discard("no_scan")
                self.ros.log("info", f"{self.config.scan_topic} is back")
            if self._pose is not None:
                self.recorder.log_scan(scan, self._pose.compose(self._laser_offset()))

    def _take_odometry(self, msg: Any) -> None:
        odom = odometry_from_ros(msg)
        now = self.ros.now()
        lag = now - odom.stamp
        if self.config.stamp_source == "receive":
            odom = replace(odom, stamp=now)
        self.stack.on_odometry(odom)
        with self._record_lock:
            self._arrived["odometry"], self._lag["odometry"] = now, lag
            self._odom_frame = odom.frame_id
            self.stats.odometry += 1
            self._pose = odom.pose
            self.recorder.log_odometry(odom)

    def _laser_offset(self) -> Any:
        car = getattr(getattr(self.stack, "config", None), "car", None)
        return Pose2D(float(getattr(car, "lidar_x", 0.0)), 0.0, 0.0)

    # -- input watch ------------------------------------------------------------------------
    def watch_inputs(self, t: float) -> None:
        """Named warnings for missing inputs and topics of the wrong type (each once per
        episode). The safety layer already holds the car at zero speed without fresh
        inputs; these lines say why."""
        if t - self._last_watch_t < WATCH_PERIOD_S:
            return
        self._last_watch_t = t
        if self._started_t is None:
            self._started_t = t
        last_scan_t = self._arrived.get("scan")
        since = last_scan_t if last_scan_t is not None else self._started_t
        if t - since >= self.config.scan_timeout_s and "no_scan" not in self._reported:
            self._reported.add("no_scan")
            self.stats.input_warnings += 1
            what = "since start" if last_scan_t is None else "since the last one"
            self.ros.log(
                "warn",
                f"no {self.config.scan_topic} (sensor_msgs/msg/LaserScan) for "
                f"{t - since:.1f} s {what}: holding the car at zero speed",
            )
        for topic, expected in self._expected.items():
            # The graph lists our own endpoint's type too: any other type is a mistake.
            wrong = [name for name in self.ros.topic_types(topic) if name != expected]
            key = f"type:{topic}"
            if wrong:
                if key not in self._reported:
                    self._reported.add(key)
                    self.stats.input_warnings += 1
                    self.ros.log(
                        "error",
                        f"{topic} carries {', '.join(wrong)}, expected {expected}: "
                        "ignoring it; the car is held at zero speed without its input",
                    )
            else:
                self._reported.discard(key)
        self._watch_safety_hold(t)

    def _watch_safety_hold(self, t: float) -> None:
        """One named line when the safety watchdog holds the car for its inputs (a refused
        scan or odometry, stale or future stamps; seen at two watches in a row, so a
        single late scan stays quiet), and one when they are usable again."""
        input_fault = getattr(getattr(self.stack, "safety", None), "input_fault", None)
        fault = input_fault(t) if input_fault is not None else None
        if fault in _MISSING_SCAN and not self._arriving("scan", t):
            self._fault_seen = None
            return  # no scan at all: the no-scan warning says so
        if fault is not None and fault == self._fault_seen and fault != self._fault_reported:
            self._fault_reported = fault
            self.stats.input_warnings += 1
            self.ros.log("warn", "safety watchdog holds the car at zero speed: "
                         + self._describe_fault(fault, t))
        elif fault is None and self._fault_reported is not None:
            self.ros.log("info", f"safety watchdog: inputs usable again after "
                         f"{self._fault_reported.replace('_', ' ')}")
            self._fault_reported = None
        self._fault_seen = fault

    def _arriving(self, source: str, t: float) -> bool:
        seen = self._arrived.get(source)
        return seen is not None and t - seen < WATCH_PERIOD_S

    def _describe_fault(self, fault: str, t: float) -> str:
        if "scan" in fault:
            source, topic = "scan", self.config.scan_topic
        elif "odometry" in fault:
            source, topic = "odometry", self.config.odom_topic
        else:  # the clock
            return fault.replace("_", " ")
        if fault.startswith("no_"):
            return f"no usable {source} on {topic} yet"
        what = fault[len(source) + 1:]
        if what in ("timeout", "future_stamp") and self._arriving(source, t):
            lag = self._lag.get(source, math.nan)
            field = "stale_timeout_s" if what == "timeout" else "max_future_stamp_s"
            config = getattr(getattr(self.stack, "safety", None), "config", None)
            side = "behind" if lag > 0 else "ahead of"
            return (f"{topic} arrives, but stamped {abs(lag):.2f} s {side} this node's clock "
                    f"({field} {getattr(config, field, math.nan):g}): sync the clocks (a bag: "
                    "play it with --clock), or set hardware.stamp_source: receive")
        if what == "timeout":
            return f"no fresh {source} on {topic}"
        return f"{topic} refused: {what.replace('_', ' ')}"

    # -- control --------------------------------------------------------------------------
    def control_step(self) -> None:
        """One control tick: Stack.control (controller + safety layer) -> /drive."""
        if self._shut_down:
            return
        t = self.ros.now()
        if self._last_control_t is not None and t < self._last_control_t - CLOCK_JUMP_BACK_S:
            self._start_over(t, self._last_control_t, switched=self._clock_switched)
        self._last_control_t, self._clock_switched = t, False
        try:
            command, state = self.stack.control(t)
            with self._record_lock:
                self.stats.control_steps += 1
                self.recorder.set_time(t, self.stats.control_steps)
                self.recorder.log_command(command, state)
        except Exception as exc:  # never leave the car driving on a broken stack
            self.stats.control_errors += 1
            command = DriveCommand(t, 0.0, 0.0)
            self._log_error(t, f"control step failed, sending a stop: {exc!r}")
        self._publish(command)
        try:
            self.watch_inputs(t)
        except Exception as exc:  # a graph query must never stop control
            self._log_error(t, f"input watch failed: {exc!r}")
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
            t, epoch = self.ros.now(), self._epoch
            request = self.stack.plan_request(t)
            if request is None:
                return  # no odometry yet
            result = self.stack.run_planner(request)  # long: no lock held
            if epoch != self._epoch:
                return  # the clock restarted meanwhile: a plan from the old timeline
            self.stack.on_plan(result)  # fits outside the Stack's control lock
            with self._record_lock:
                self.recorder.log_plan(result)
            self.stats.planner_cycles += 1
            self.stats.plans_solved += int(result.solved)
            self.stats.last_plan_status = result.status
            self.stats.last_plan_compute_s = result.compute_time_s
            self._watch_start_on_map(result.status, request)
        except Exception as exc:  # control keeps tracking the last plan
            self.stats.planner_errors += 1
            self._log_error(self.ros.now(), f"planning cycle failed: {exc!r}")
        finally:
            self._planning.release()

    def _watch_start_on_map(self, status: str, request: Any) -> None:
        """One named line when the pose the stack plans from lies off the track's map (a
        pose in another frame, or another building's map): nothing can be planned."""
        with self._record_lock:
            if status != "start_off_map":
                self._reported.discard("off_map")
                return
            if "off_map" in self._reported:
                return
            self._reported.add("off_map")
            self.stats.input_warnings += 1
            frame = self._odom_frame
        start = request.start
        self.ros.log("warn", f"the car's pose ({start.x:.2f}, {start.y:.2f}) on "
                     f"{self.config.odom_topic} (frame {frame!r}) is off the track's map: no "
                     "plan, the car stays stopped; the stack needs base_link in the map frame "
                     "of the scenario's track (e.g. the particle filter's /pf/pose/odom)")

    def clock_switched(self) -> None:
        """The node's clock was switched on purpose (``use_sim_time`` on, when /clock
        appeared): the jump to sim time that follows is expected, not a restart."""
        self._clock_switched = True

    def _start_over(self, t: float, last_t: float, *, switched: bool = False) -> None:
        """The clock jumped back: everything stamped on the old timeline (the Stack's map,
        plan and safety state, the node's watch and status times) starts over at ``t``."""
        if switched:
            self.ros.log("info", f"the stack starts over on sim time ({t:.2f} s)")
        else:
            self.ros.log("warn", f"the clock jumped back {last_t - t:.1f} s, to {t:.2f} s (a "
                         "restarted simulator, a bag played in a loop?): the stack starts "
                         "over (map, plan, safety state)")
        self.stack.restart()
        with self._record_lock:
            self._epoch += 1
            self._started_t = t
            self._last_watch_t, self._last_error_log_t = -math.inf, -math.inf
            self._last_status_t = None
            self._arrived.clear()
            self._lag.clear()
            self._fault_seen = self._fault_reported = None
            self._reported.discard("no_scan")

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
