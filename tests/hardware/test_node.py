"""Tests of the hardware node's logic with a fake clock and fake topics (no ROS needed).

Messages are real ROS 2 classes from rosbags' typestore, built by ros/convert.py,
so what the node publishes is checked to serialise to CDR as on the wire.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from sbamp_twin.controllers.safety import SafetyConfig, SafetyLayer
from sbamp_twin.errors import UserInputError
from sbamp_twin.hardware.node import HardwareConfig, StackNode
from sbamp_twin.messages import (
    ControllerState,
    DriveCommand,
    Odometry,
    Path,
    PlanResult,
    Pose2D,
    Scan,
    Twist2D,
)
from sbamp_twin.params import F1TENTH
from sbamp_twin.ros.convert import (
    ACKERMANN_DRIVE_STAMPED,
    LASER_SCAN,
    ODOMETRY,
    RosbagsTypes,
    drive_from_ros,
    odometry_to_ros,
    ros2_typestore,
    scan_to_ros,
)

TYPES = RosbagsTypes()
REAL_TIMEOUT_S = 10.0  # only guards against a hang; never reached when the node is right


# -- fakes --------------------------------------------------------------------------------
class FakePublisher:
    def __init__(self) -> None:
        self.messages: list[Any] = []

    def publish(self, msg: Any) -> None:
        self.messages.append(msg)


@dataclass
class FakeTimer:
    period_s: float
    callback: Callable[[], None]
    group: str


class FakeRos:
    """RosInterface with a settable clock; timers are fired by the test."""

    def __init__(self) -> None:
        self.t = 0.0
        self.subscriptions: dict[str, tuple[str, Callable[[Any], None], str]] = {}
        self.publishers: dict[str, tuple[str, FakePublisher]] = {}
        self.timers: list[FakeTimer] = []
        self.logs: list[tuple[str, str]] = []
        self.graph: dict[str, list[str]] = {}  # topic -> types other nodes use

    def now(self) -> float:
        return self.t

    def topic_types(self, topic: str) -> list[str]:
        return self.graph.get(topic, [])

    def subscribe(self, topic: str, msg_type_name: str, callback: Any, qos: str) -> None:
        self.subscriptions[topic] = (msg_type_name, callback, qos)

    def publisher(self, topic: str, msg_type_name: str, qos: str = "reliable") -> FakePublisher:
        pub = FakePublisher()
        self.publishers[topic] = (msg_type_name, pub)
        return pub

    def timer(self, period_s: float, callback: Any, group: str) -> None:
        self.timers.append(FakeTimer(period_s, callback, group))

    def log(self, level: str, text: str) -> None:
        self.logs.append((level, text))

    # test helpers
    def deliver(self, topic: str, msg: Any) -> None:
        self.subscriptions[topic][1](msg)

    def timer_of(self, group: str) -> FakeTimer:
        (timer,) = [t for t in self.timers if t.group == group]
        return timer

    def drives(self, topic: str = "/drive") -> list[DriveCommand]:
        return [drive_from_ros(m) for m in self.publishers[topic][1].messages]


class FakeStack:
    """Records calls; drives at 1 m/s through a real SafetyLayer once a plan arrived.

    Like the real Stack it guards itself (the node calls it from three threads), and it
    flags what must never happen: two planning cycles at once, or two control steps at
    once. It counts control steps made while ``run_planner`` is in progress.
    """

    def __init__(
        self, safety: SafetyLayer | None = None, plan_gate: Callable[[], None] | None = None
    ):
        self.safety = safety or SafetyLayer(SafetyConfig(aeb_enabled=False), F1TENTH)
        self.scans: list[Scan] = []
        self.odoms: list[Odometry] = []
        self.plans: list[PlanResult] = []
        self.plan_gate = plan_gate
        self.planning = threading.Event()
        self.controls_during_planning = 0
        self.overlap = False
        self._busy = threading.Lock()
        self._planners = 0  # planning cycles in progress
        self._controls = 0  # control steps in progress

    def _enter(self) -> None:
        self._busy.acquire()

    def on_scan(self, scan: Scan) -> None:
        self._enter()
        self.scans.append(scan)
        self.safety.on_scan(scan)
        self._busy.release()

    def on_odometry(self, odom: Odometry) -> None:
        self._enter()
        self.odoms.append(odom)
        self.safety.on_odometry(odom)
        self._busy.release()

    def plan_request(self, t: float) -> float | None:
        self._enter()
        self._busy.release()
        return t if self.odoms else None

    def run_planner(self, request: float) -> PlanResult:
        self._planners += 1
        self.overlap |= self._planners > 1
        self.planning.set()
        if self.plan_gate is not None:
            self.plan_gate()
        self.planning.clear()
        self._planners -= 1
        path = Path(request, np.array([[0.0, 0.0], [1.0, 0.0]]))
        return PlanResult(request, "solved", path, np.array([1.0, 0.0]), compute_time_s=0.1)

    def on_plan(self, result: PlanResult) -> None:
        self._enter()
        self.plans.append(result)
        self._busy.release()

    def restart(self) -> None:
        self.safety.reset()
        self.plans.clear()

    def control(self, t: float) -> tuple[DriveCommand, ControllerState]:
        self._controls += 1
        self.overlap |= self._controls > 1
        self._enter()
        if self.planning.is_set():
            self.controls_during_planning += 1
        speed = 1.0 if self.plans else 0.0
        cmd = self.safety.filter(DriveCommand(t, speed, 0.05), t)
        self._busy.release()
        self._controls -= 1
        return cmd, ControllerState(t, "fake", bool(self.plans))


def scan_msg(t: float) -> Any:
    ranges = np.full(811, 3.0, dtype=np.float32)
    scan = Scan(t, -0.75 * math.pi, 1.5 * math.pi / 810, 0.05, 25.0, ranges)
    return scan_to_ros(TYPES, scan)


def odom_msg(t: float, vx: float = 0.0) -> Any:
    return odometry_to_ros(TYPES, Odometry(t, Pose2D(1.0, 2.0, 0.3), Twist2D(vx, 0.0, 0.0)))


def make_node(config: HardwareConfig | None = None, stack: FakeStack | None = None, **kw: Any):
    ros, stack = FakeRos(), stack or FakeStack()
    node = StackNode(
        ros,
        stack,
        config or HardwareConfig(),
        control_hz=kw.get("control_hz", 60.0),
        planner_period_s=kw.get("planner_period_s", 0.25),
        types=TYPES,
    )
    return ros, stack, node


# -- wiring -------------------------------------------------------------------------------
def test_node_wires_the_f1tenth_topics_types_qos_and_timer_groups() -> None:
    ros, _, _ = make_node(HardwareConfig(odom_topic="/pf/pose/odom"), control_hz=100.0)
    assert ros.subscriptions["/scan"][0] == LASER_SCAN
    assert ros.subscriptions["/pf/pose/odom"][0] == ODOMETRY
    assert {q for _, _, q in ros.subscriptions.values()} == {"sensor"}
    assert ros.publishers["/drive"][0] == ACKERMANN_DRIVE_STAMPED
    assert ros.timer_of("control").period_s == pytest.approx(0.01)
    assert ros.timer_of("planner").period_s == pytest.approx(0.25)


def test_node_rejects_a_control_rate_below_60_hz() -> None:
    with pytest.raises(UserInputError, match="control_hz"):
        make_node(control_hz=30.0)


def test_hardware_config_rejects_an_empty_topic() -> None:
    with pytest.raises(ValueError, match="drive_topic"):
        HardwareConfig(drive_topic="")


def test_ros_messages_reach_the_stack_as_typed_messages() -> None:
    ros, stack, _ = make_node()
    ros.deliver("/scan", scan_msg(1.25))
    ros.deliver("/odom", odom_msg(1.5, vx=0.7))
    assert stack.scans[0].stamp == pytest.approx(1.25)
    assert stack.scans[0].num_beams == 811
    odom = stack.odoms[0]
    assert (odom.pose.x, odom.pose.y, odom.pose.theta) == pytest.approx((1.0, 2.0, 0.3))
    assert odom.twist.vx == pytest.approx(0.7)


def test_receive_stamps_replace_header_stamps_when_configured() -> None:
    ros, stack, _ = make_node(HardwareConfig(stamp_source="receive"))
    ros.t = 42.0
    ros.deliver("/scan", scan_msg(0.0))
    ros.deliver("/odom", odom_msg(0.0))
    assert stack.scans[0].stamp == 42.0
    assert stack.odoms[0].stamp == 42.0


def test_control_publishes_serialisable_ackermann_commands_at_the_node_time() -> None:
    ros, stack, node = make_node()
    stack.plans.append(PlanResult(0.0, "solved", None, np.zeros(2)))
    for k in range(1, 11):
        ros.t = k / 60
        ros.deliver("/scan", scan_msg(ros.t))
        ros.deliver("/odom", odom_msg(ros.t, vx=1.0))
        ros.timer_of("control").callback()
    drives = ros.drives()
    assert [d.stamp for d in drives] == pytest.approx([k / 60 for k in range(1, 11)])
    assert drives[-1].speed == pytest.approx(1.0)
    msg = ros.publishers["/drive"][1].messages[-1]
    assert msg.header.frame_id == "base_link"
    raw = ros2_typestore().serialize_cdr(msg, ACKERMANN_DRIVE_STAMPED)
    back = ros2_typestore().deserialize_cdr(raw, ACKERMANN_DRIVE_STAMPED)
    assert back.drive.speed == pytest.approx(1.0)
    assert node.stats.control_steps == 10


# -- safety through the node --------------------------------------------------------------
def test_node_stops_the_car_within_one_control_period_after_scans_stop() -> None:
    ros, stack, _ = make_node()
    stack.plans.append(PlanResult(0.0, "solved", None, np.zeros(2)))
    last_scan = -1.0
    for k in range(1, 120):
        ros.t = k / 60
        if ros.t <= 1.0 and k % 4 == 0:  # 15 Hz scans until t = 1 s
            ros.deliver("/scan", scan_msg(ros.t))
            last_scan = ros.t
        ros.deliver("/odom", odom_msg(ros.t, vx=1.0))
        ros.timer_of("control").callback()
    drives = ros.drives()
    moving = [d for d in drives if 0.3 < d.stamp <= last_scan + 0.1 - 1e-9]
    assert moving and all(d.speed > 0.5 for d in moving)
    stale_at = last_scan + 0.1
    first_stop = min(d.stamp for d in drives if d.stamp > 0.3 and d.speed == 0.0)
    assert stale_at - 1e-9 <= first_stop <= stale_at + 1 / 60 + 1e-9
    assert all(d.speed == 0.0 for d in drives if d.stamp >= first_stop)


def test_a_failing_control_step_publishes_a_stop_and_logs_once_per_second() -> None:
    ros, stack, node = make_node()

    def broken(t: float) -> Any:
        raise RuntimeError("controller blew up")

    stack.control = broken  # type: ignore[method-assign]
    for k in range(1, 31):
        ros.t = k / 60
        ros.timer_of("control").callback()
    assert [d.speed for d in ros.drives()] == [0.0] * 30
    errors = [text for level, text in ros.logs if level == "error"]
    assert len(errors) == 1 and "controller blew up" in errors[0]
    assert node.stats.control_errors == 30


def test_shutdown_sends_one_zero_speed_command_and_silences_control() -> None:
    ros, stack, node = make_node()
    stack.plans.append(PlanResult(0.0, "solved", None, np.zeros(2)))
    ros.t = 0.5
    ros.deliver("/scan", scan_msg(0.5))
    ros.deliver("/odom", odom_msg(0.5, vx=1.0))
    ros.timer_of("control").callback()
    node.shutdown()
    node.shutdown()
    ros.t = 0.52
    ros.timer_of("control").callback()
    drives = ros.drives()
    assert len(drives) == 2
    assert drives[-1].speed == 0.0 and drives[-1].stamp == 0.5


# -- planning off the control path ---------------------------------------------------------
def test_planner_cycle_snapshots_computes_and_delivers_a_plan() -> None:
    ros, stack, node = make_node()
    ros.timer_of("planner").callback()  # no odometry yet: nothing to plan
    assert stack.plans == []
    ros.t = 0.3
    ros.deliver("/odom", odom_msg(0.3))
    ros.timer_of("planner").callback()
    assert [p.stamp for p in stack.plans] == [0.3]
    assert node.stats.plans_solved == 1


def test_a_failing_planning_cycle_is_logged_and_control_goes_on() -> None:
    ros, stack, node = make_node()

    def broken(request: Any) -> PlanResult:
        raise ValueError("tree exploded")

    stack.run_planner = broken  # type: ignore[method-assign]
    ros.deliver("/odom", odom_msg(0.0))
    ros.timer_of("planner").callback()
    ros.t = 0.01
    ros.timer_of("control").callback()
    assert node.stats.planner_errors == 1
    assert any("tree exploded" in text for _, text in ros.logs)
    assert len(ros.drives()) == 1


def test_control_ticks_keep_their_period_while_a_plan_takes_several_periods() -> None:
    """A fake planner that needs 6 control periods of (fake) time: the planner timer's
    callback runs on its own thread, as in the executor, while the test fires control
    ticks on the main thread at the control period. Every tick must publish on time while
    the plan is being computed, and the plan must then be delivered."""
    clock = threading.Condition()
    period = 1 / 60
    started_at: list[float] = []

    def gate() -> None:  # block until 6 control periods of fake time have passed
        with clock:
            started_at.append(ros.t)
            clock.wait_for(lambda: ros.t >= started_at[0] + 6 * period - 1e-12, REAL_TIMEOUT_S)

    stack = FakeStack(plan_gate=gate)
    ros, _, node = make_node(stack=stack)
    ros.deliver("/scan", scan_msg(0.0))
    ros.deliver("/odom", odom_msg(0.0))
    worker = threading.Thread(target=ros.timer_of("planner").callback)
    worker.start()
    assert stack.planning.wait(REAL_TIMEOUT_S), "the planner never started"
    for k in range(1, 13):
        with clock:
            ros.t = k * period
            clock.notify_all()
        ros.deliver("/odom", odom_msg(ros.t))
        ros.deliver("/scan", scan_msg(ros.t))
        ros.timer_of("control").callback()
        if k == 6:
            worker.join(REAL_TIMEOUT_S)
            assert not worker.is_alive()
    drives = ros.drives()
    assert [d.stamp for d in drives] == pytest.approx([k * period for k in range(1, 13)])
    assert stack.controls_during_planning >= 5  # ticks 1-5 ran while the plan was computing
    assert len(stack.plans) == 1 and not stack.overlap
    assert drives[0].speed == 0.0 and drives[-1].speed > 0.0  # the plan was then used
    assert node.stats.planner_cycles == 1


def test_an_overlapping_planner_tick_is_skipped_not_queued() -> None:
    release = threading.Event()
    stack = FakeStack(plan_gate=lambda: release.wait(REAL_TIMEOUT_S))
    ros, _, node = make_node(stack=stack)
    ros.deliver("/odom", odom_msg(0.0))
    worker = threading.Thread(target=ros.timer_of("planner").callback)
    worker.start()
    assert stack.planning.wait(REAL_TIMEOUT_S)
    ros.timer_of("planner").callback()  # a second tick while the first is computing
    release.set()
    worker.join(REAL_TIMEOUT_S)
    assert node.stats.planner_busy_skips == 1
    assert node.stats.planner_cycles == 1


# -- the real Stack behind the node ---------------------------------------------------------
def test_node_drives_the_real_stack_built_from_a_scenario_and_stops_when_inputs_stop(
    tmp_path: Any,
) -> None:
    """The scenario -> Stack path the car uses, minus rclpy: odometry on the straightaway
    start, empty scans, planning cycles run by the test, control ticks at 60 Hz."""
    from sbamp_twin.hardware.run import build_hardware_stack
    from sbamp_twin.scenario import load_scenario

    scenario_file = tmp_path / "car.yaml"
    scenario_file.write_text(
        "name: car\ntrack: straightaway\nduration_s: 10\nbackend: hardware\n"
        "hardware: {odom_topic: /pf/pose/odom, stale_timeout_s: 0.15}\n"
    )
    hw, config, stack = build_hardware_stack(load_scenario(scenario_file))
    assert hw.odom_topic == "/pf/pose/odom"
    assert config.safety.stale_timeout_s == 0.15
    ros = FakeRos()
    node = StackNode(
        ros,
        stack,
        hw,
        control_hz=config.control_hz,
        planner_period_s=config.planner_period_s,
        types=TYPES,
    )
    start = stack.centerline.points[0]
    heading = float(stack.centerline.headings()[0])
    x, speed = 0.0, 0.0
    for k in range(1, 121):
        ros.t = k / 60
        pose = Pose2D(start[0] + x * math.cos(heading), start[1] + x * math.sin(heading), heading)
        if ros.t <= 1.5:
            ros.deliver(
                hw.odom_topic, odometry_to_ros(TYPES, Odometry(ros.t, pose, Twist2D(speed)))
            )
            if k % 4 == 0:
                ranges = np.full(811, np.inf, dtype=np.float32)
                scan = Scan(ros.t, -0.75 * math.pi, 1.5 * math.pi / 810, 0.05, 25.0, ranges)
                ros.deliver(hw.scan_topic, scan_to_ros(TYPES, scan))
        if k % 15 == 1:
            ros.timer_of("planner").callback()
        ros.timer_of("control").callback()
        speed = ros.drives()[-1].speed
        x += speed / 60
    drives = ros.drives()
    assert node.stats.planner_cycles >= 1 and node.stats.control_errors == 0
    assert max(d.speed for d in drives if d.stamp <= 1.5) > 0.3  # it drove
    assert all(d.speed == 0.0 for d in drives if d.stamp > 1.5 + 0.15 + 1 / 60)  # then stopped
    assert stack.safety.episodes["watchdog"] >= 1


def test_no_scan_for_the_timeout_after_start_is_a_named_warning_and_zero_speed() -> None:
    ros, _, _ = make_node()
    control = ros.timer_of("control")
    ros.deliver("/odom", odom_msg(0.0))
    for k in range(1, 200):  # 200 control steps at 60 Hz: 3.3 s, no scan at all
        ros.t = k / 60.0
        control.callback()
    warns = [text for level, text in ros.logs if level == "warn"]
    assert len(warns) == 1, warns  # once per episode, not once per step
    assert warns[0].startswith("no /scan (sensor_msgs/msg/LaserScan) for 2.")
    assert "since start" in warns[0] and "zero speed" in warns[0]
    _, pub = ros.publishers["/drive"]
    assert pub.messages and all(m.drive.speed == 0.0 for m in pub.messages)


def test_a_topic_of_the_wrong_type_is_a_named_error_once() -> None:
    ros, _, _ = make_node()
    ros.graph["/scan"] = ["std_msgs/msg/String"]
    control = ros.timer_of("control")
    for k in range(1, 120):
        ros.t = k / 60.0
        control.callback()
    errors = [text for level, text in ros.logs if level == "error"]
    assert errors == [
        "/scan carries std_msgs/msg/String, expected sensor_msgs/msg/LaserScan: ignoring it; "
        "the car is held at zero speed without its input"
    ]


# -- the safety watchdog's hold, named in the log ---------------------------------------------
def _drive_for(ros: FakeRos, seconds: float, scan: Callable[[float], Any] | None,
               odom: bool = True) -> None:
    """Control ticks at 60 Hz from the current time, odometry every tick, a scan from
    ``scan(t)`` every 4th tick (15 Hz), a plan once."""
    control, start = ros.timer_of("control"), round(ros.t * 60)
    for k in range(start + 1, start + 1 + round(seconds * 60)):
        ros.t = k / 60.0
        if odom:
            ros.deliver("/odom", odom_msg(ros.t))
        if scan is not None and k % 4 == 0:
            ros.deliver("/scan", scan(ros.t))
        if k == 1:
            ros.timer_of("planner").callback()
        control.callback()


def _blind_scan_msg(t: float) -> Any:
    scan = Scan(t, -0.75 * math.pi, 1.5 * math.pi / 810, 0.05, 25.0,
                np.full(811, np.nan, dtype=np.float32))
    return scan_to_ros(TYPES, scan)


def test_a_blind_lidar_is_named_once_and_its_recovery_too() -> None:
    ros, _, _ = make_node()
    _drive_for(ros, 1.0, scan_msg)
    assert ros.drives()[-1].speed > 0.0 and not ros.logs[1:]
    _drive_for(ros, 3.0, _blind_scan_msg)
    assert ros.drives()[-1].speed == 0.0
    warns = [text for level, text in ros.logs if level == "warn"]
    assert warns == ["safety watchdog holds the car at zero speed: "
                     "/scan refused: too few valid beams"]
    _drive_for(ros, 1.0, scan_msg)
    assert ros.drives()[-1].speed > 0.0
    assert ros.logs[-1] == ("info", "safety watchdog: inputs usable again after "
                                    "scan too few valid beams")


def test_scans_stamped_behind_the_node_clock_name_the_lag_and_stamp_source() -> None:
    ros, _, _ = make_node()
    _drive_for(ros, 2.0, lambda t: scan_msg(t - 0.5))
    assert ros.drives()[-1].speed == 0.0
    warns = [text for level, text in ros.logs if level == "warn"]
    assert warns == ["safety watchdog holds the car at zero speed: /scan arrives, but stamped "
                     "0.50 s behind this node's clock (stale_timeout_s 0.1): sync the clocks "
                     "(a bag: play it with --clock), or set hardware.stamp_source: receive"]


def test_no_odometry_while_scans_arrive_is_a_named_warning() -> None:
    ros, _, _ = make_node()
    _drive_for(ros, 2.0, scan_msg, odom=False)
    warns = [text for level, text in ros.logs if level == "warn"]
    assert warns == ["safety watchdog holds the car at zero speed: "
                     "no usable odometry on /odom yet"]
    assert all(d.speed == 0.0 for d in ros.drives())


def test_a_single_late_scan_does_not_warn() -> None:
    ros, _, _ = make_node()
    _drive_for(ros, 1.0, scan_msg)
    _drive_for(ros, 0.3, None)  # one gap of 0.3 s: a watchdog stop, no log line
    _drive_for(ros, 1.0, scan_msg)
    assert [level for level, _ in ros.logs] == ["info"]


def test_scans_stamped_ahead_of_the_node_clock_name_the_future_limit() -> None:
    ros, _, _ = make_node()
    _drive_for(ros, 2.0, lambda t: scan_msg(t + 5.0))
    warns = [text for level, text in ros.logs if level == "warn"]
    assert warns == ["safety watchdog holds the car at zero speed: /scan arrives, but stamped "
                     "5.00 s ahead of this node's clock (max_future_stamp_s 0.05): sync the "
                     "clocks (a bag: play it with --clock), or set hardware.stamp_source: "
                     "receive"]


def test_scans_coming_back_after_the_no_scan_warning_are_logged() -> None:
    ros, _, _ = make_node()
    _drive_for(ros, 1.0, scan_msg)
    _drive_for(ros, 3.0, None)
    _drive_for(ros, 1.0, scan_msg)
    assert ros.logs[-2][1].startswith("no /scan")
    assert ros.logs[-1] == ("info", "/scan is back")
    assert ros.drives()[-1].speed > 0.0


# -- a clock that jumps back: a restarted simulator, a bag played in a loop ----------------------
def _corridor_scan_msg(t: float) -> Any:
    """The lidar in the middle of a 2 m wide corridor (walls 1 m to each side)."""
    angles = -0.75 * math.pi + np.arange(812) * (1.5 * math.pi / 811)
    with np.errstate(divide="ignore"):
        ranges = np.minimum(np.abs(1.0 / np.sin(angles)), 25.0).astype(np.float32)
    return scan_to_ros(TYPES, Scan(t, -0.75 * math.pi, 1.5 * math.pi / 811, 0.05, 25.0,
                                   ranges))


def test_after_the_clock_jumps_back_the_real_stack_starts_over_and_drives_again(
        tmp_path: Any) -> None:
    """Before, the controller waited for a dwell time stamped 1000 s ahead: the car slowed
    to a stop and stayed there, and the node's watch and status lines fell silent."""
    from sbamp_twin.hardware.run import build_hardware_stack
    from sbamp_twin.scenario import load_scenario

    scenario_file = tmp_path / "car.yaml"
    scenario_file.write_text("name: car\ntrack: straightaway\nduration_s: 10\n"
                             "backend: hardware\nhardware: {status_period_s: 1.0}\n")
    hw, _, stack = build_hardware_stack(load_scenario(scenario_file))
    ros = FakeRos()
    ros.t = 1000.0
    StackNode(ros, stack, hw, control_hz=60.0, planner_period_s=0.25, types=TYPES)
    x = speed = 0.0

    def drive(t0: float, seconds: float, scans: Callable[[float], Any]) -> list[float]:
        nonlocal x, speed
        speeds = []
        for k in range(1, round(seconds * 60) + 1):
            ros.t = t0 + k / 60
            ros.deliver(hw.odom_topic, odometry_to_ros(
                TYPES, Odometry(ros.t, Pose2D(x, 0.0, 0.0), Twist2D(speed))))
            if k % 4 == 0:
                ros.deliver(hw.scan_topic, scans(ros.t))
            if k % 15 == 1:
                ros.timer_of("planner").callback()
            ros.timer_of("control").callback()
            speed = ros.drives()[-1].speed
            speeds.append(speed)
            x += speed / 60
        return speeds

    assert min(drive(1000.0, 5.0, _corridor_scan_msg)[-60:]) > 0.9
    after = drive(5.0, 5.0, _corridor_scan_msg)  # the clock restarted, the car drove on
    assert min(after[-60:]) > 0.9  # driving again, as after a fresh start
    jumps = [text for level, text in ros.logs if level == "warn" and "jumped back" in text]
    assert jumps == ["the clock jumped back 1000.0 s, to 5.02 s (a restarted simulator, a bag "
                     "played in a loop?): the stack starts over (map, plan, safety state)"]
    n_logs = len(ros.logs)
    drive(10.0, 2.0, _blind_scan_msg)  # the node's watch and status run on the new timeline
    assert any("too few valid beams" in text for _, text in ros.logs[n_logs:])
    assert any(text.startswith("control steps") for _, text in ros.logs[n_logs:])


def test_a_pose_off_the_tracks_map_is_named_once(tmp_path: Any) -> None:
    """Wheel odometry in another frame, or another building's map: RRT* cannot start, the
    car stays stopped, and the log says why (it only showed `last start_off_map`)."""
    from sbamp_twin.hardware.run import build_hardware_stack
    from sbamp_twin.scenario import load_scenario

    scenario_file = tmp_path / "car.yaml"
    scenario_file.write_text("name: car\ntrack: straightaway\nduration_s: 10\n"
                             "backend: hardware\n")
    hw, _, stack = build_hardware_stack(load_scenario(scenario_file))
    ros = FakeRos()
    StackNode(ros, stack, hw, control_hz=60.0, planner_period_s=0.25, types=TYPES)
    for k in range(1, 180):
        ros.t = k / 60
        odom = Odometry(ros.t, Pose2D(500.0, 300.0, 0.0), Twist2D(), frame_id="odom")
        ros.deliver("/odom", odometry_to_ros(TYPES, odom))
        if k % 4 == 0:
            ros.deliver("/scan", _corridor_scan_msg(ros.t))
        if k % 15 == 1:
            ros.timer_of("planner").callback()
        ros.timer_of("control").callback()
    assert all(d.speed == 0.0 for d in ros.drives())
    warns = [text for level, text in ros.logs if level == "warn"]
    assert warns == ["the car's pose (500.00, 300.00) on /odom (frame 'odom') is off the "
                     "track's map: no plan, the car stays stopped; the stack needs base_link "
                     "in the map frame of the scenario's track (e.g. the particle filter's "
                     "/pf/pose/odom)"]


def test_a_sim_clock_that_starts_late_is_no_scan_timeout() -> None:
    """On use_sim_time the clock reads 0 until the first /clock: the node is built at 0,
    the first control tick comes at the sim time (100 s); no scan is missing since 0."""
    ros, _, _ = make_node()
    ros.t = 100.0
    _drive_for(ros, 1.0, scan_msg)
    assert [text for level, text in ros.logs if level != "info"] == []


def test_switching_to_sim_time_on_purpose_is_no_clock_jump() -> None:
    """use_sim_time: auto with a bridge started after the stack: the clock goes from wall
    time to sim time, and run.py tells the node (``clock_switched``)."""
    ros, _, node = make_node()
    ros.t = 1.8e9
    _drive_for(ros, 0.1, None, odom=False)
    node.clock_switched()
    ros.t = 100.0
    _drive_for(ros, 1.0, scan_msg)
    assert [text for level, text in ros.logs if level != "info"] == []
    assert ("info", "the stack starts over on sim time (100.02 s)") in ros.logs


def test_a_sensor_message_that_fails_is_logged_and_control_goes_on() -> None:
    """A callback that raises ends rclpy's executor thread, and control with it (the node
    hung, silent, with no more /drive); now the failure is logged (once per second)."""

    class FailingRecorder:
        def __getattr__(self, name: str) -> Any:
            def fail(*args: Any, **kwargs: Any) -> None:
                raise OSError("No space left on device")
            return fail

    ros, stack = FakeRos(), FakeStack()
    StackNode(ros, stack, HardwareConfig(), control_hz=60.0, planner_period_s=0.25,
              types=TYPES, recorder=FailingRecorder())  # type: ignore[arg-type]
    control = ros.timer_of("control")
    for k in range(1, 61):
        ros.t = k / 60
        ros.deliver("/odom", odom_msg(ros.t))
        ros.deliver("/scan", scan_msg(ros.t))
        control.callback()  # its recorder call fails too: control's own guard sends a stop
    errors = [text for level, text in ros.logs if level == "error"]
    assert errors and errors[0].startswith("/odom message failed: OSError('No space left")
    assert len(errors) <= 2  # one line per second, not one per message
    assert len(ros.drives()) == 60
