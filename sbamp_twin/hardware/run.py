"""``sbamp-twin run SCENARIO --hardware``: the scenario's stack on the car over ROS 2.

The car is the physical F1/10 car (f1tenth_system) or its rehearsal twin
(``sbamp-twin bridge``); this side does not know which. With ``hardware.use_sim_time:
auto`` the node follows ``/clock`` when something publishes it at start (the bridge
does). With ``--out DIR`` the node records its inputs and outputs to ``DIR/run.mcap`` as a
sim run does, so every car run can be replayed (``sbamp-twin replay``).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sbamp_twin.errors import UserInputError
from sbamp_twin.hardware.node import StackNode
from sbamp_twin.interrupts import sigterm_as_interrupt
from sbamp_twin.messages import Odometry, Pose2D, Scan, Twist2D
from sbamp_twin.recording.base import NullRecorder, StaticScene
from sbamp_twin.recording.factory import open_recorders
from sbamp_twin.ros.config import HardwareConfig, hardware_config
from sbamp_twin.ros.convert import RclpyTypes
from sbamp_twin.ros.rclpy_adapter import RclpyInterface, require_ros_messages
from sbamp_twin.runtime.sim_runner import named_seeds
from sbamp_twin.runtime.stack import Stack
from sbamp_twin.scenario import load_scenario
from sbamp_twin.sim.tracks import load_track

if TYPE_CHECKING:
    from sbamp_twin.runtime.config import StackConfig
    from sbamp_twin.runtime.stack import Stack
    from sbamp_twin.scenario import Scenario

# While RRT* runs in Python it holds the GIL; a 1 ms switch interval (default 5 ms) lets
# the control thread in within ~1 ms, well inside a 16.7 ms control period.
GIL_SWITCH_INTERVAL_S = 0.001
CLOCK_DISCOVERY_S = 2.0  # how long "auto" waits to see a /clock publisher


def build_hardware_stack(scenario: Scenario) -> tuple[HardwareConfig, StackConfig, Stack]:
    """The scenario's hardware section, stack config and Stack, as the car runs them.

    ``hardware.stale_timeout_s``, when set, replaces ``safety.stale_timeout_s``.
    """

    hw = hardware_config(scenario.hardware, scenario.source or "<scenario>")
    config = scenario.stack_config()
    if hw.stale_timeout_s is not None:
        config = config.replace(safety=config.safety.replace(stale_timeout_s=hw.stale_timeout_s))
    track = load_track(scenario.track, centerline=scenario.centerline)
    # The same named seed as a sim run, so the car's RRT* draws what the twin's draws.
    seed = named_seeds(scenario.seed)["stack"]
    stack = Stack(config, track.centerline, bounds=track.bounds, seed=seed)
    return hw, config, stack


def warm_up(config: StackConfig, track: Any) -> float:
    """One scan, plan and control step on a throwaway Stack; returns the wall seconds.

    The first planning cycle loads (or compiles) the grid, RRT* and controller kernels,
    which holds the GIL for seconds: done live, it would starve the control timer on the
    car. Doing it before the drive publisher exists keeps the first live cycle short.
    """



    t0 = time.perf_counter()
    cl = track.centerline
    start = Pose2D(float(cl.points[0][0]), float(cl.points[0][1]), float(cl.headings()[0]))
    stack = Stack(config, cl, bounds=track.bounds, seed=0)
    ranges = np.full(812, np.inf, dtype=np.float32)
    scan = Scan(0.05, -0.75 * math.pi, 1.5 * math.pi / 811, 0.05, 25.0, ranges)
    stack.on_odometry(Odometry(0.05, start, Twist2D(0.0, 0.0, 0.0)))
    stack.on_scan(scan)
    request = stack.plan_request(0.1)
    if request is not None:
        stack.on_plan(stack.run_planner(request))
    stack.control(0.1)
    return time.perf_counter() - t0


def _follow_clock_when_published(ros: Any, clock_topic: str) -> list[Callable[[], None]]:
    """``use_sim_time: auto``: switch to sim time as soon as someone publishes /clock (at
    start, or later: a bridge started after the stack); the node's timers follow. Returns
    the list of hooks a later switch calls (the node's ``clock_switched``)."""
    # lazy: rclpy is optional (the ros extra or a sourced ROS 2)
    from rclpy.parameter import Parameter

    hooks: list[Callable[[], None]] = []

    def switch() -> None:
        ros.node.set_parameters([Parameter("use_sim_time", value=True)])
        ros.log("info", f"{clock_topic} is published: following sim time")
        for hook in hooks:
            hook()

    if ros.wait_for_publishers(clock_topic, CLOCK_DISCOVERY_S):
        switch()
        return hooks
    switched = False

    def check() -> None:
        nonlocal switched
        if not switched and ros.publishers_of(clock_topic) > 0:
            switched = True
            switch()

    ros.timer(0.25, check, "control")
    return hooks


def _load(scenario: Path | str | Scenario) -> Scenario:
    if isinstance(scenario, str | Path):
        path = Path(scenario)
        if not path.is_file():
            raise UserInputError(f"scenario file not found: {path}")
        require_ros_messages()  # before anything heavy is parsed

        return load_scenario(path)
    require_ros_messages()
    return scenario


def run_hardware(
    scenario: Path | str | Scenario, out: Path | None = None, duration_s: float | None = None
) -> int:
    """Run a scenario's stack on the car until Ctrl-C (or ``duration_s`` of ROS time).

    Returns 0 after a clean stop (a zero-speed command is the last thing published).
    Raises ``UserInputError`` (the CLI prints one line and exits 2) for a missing file, a
    bad scenario, or ``HardwareUnavailableError`` when ROS 2 is not installed.
    """
    scenario = _load(scenario)

    hw, config, stack = build_hardware_stack(scenario)

    warm_s = warm_up(config, load_track(scenario.track, centerline=scenario.centerline))
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    ros = RclpyInterface(hw.node_name, qos_depth=hw.qos_depth, use_sim_time=hw.use_sim_time == "on")
    on_clock_switch: list[Callable[[], None]] = []
    if hw.use_sim_time == "auto":
        on_clock_switch = _follow_clock_when_published(ros, hw.clock_topic)
    ros.log("info", f"stack warmed up in {warm_s:.1f} s")
    recorder = _open_recorder(scenario, out)
    with sigterm_as_interrupt():  # SIGTERM stops the stack like Ctrl-C
        try:
            node = StackNode(
                ros,
                stack,
                hw,
                control_hz=config.control_hz,
                planner_period_s=config.planner_period_s,
                types=RclpyTypes(),
                recorder=recorder,
            )
            on_clock_switch.append(node.clock_switched)
            done = threading.Event()
            if duration_s is not None:
                t0 = ros.now()
                ros.timer(0.05, lambda: done.set() if ros.now() - t0 >= duration_s else None,
                          "control")
            try:
                ros.spin_in_background()
                while not done.wait(0.1):
                    pass
            except KeyboardInterrupt:
                pass
            finally:
                node.shutdown()  # the zero-speed command, while the context is still up
        finally:
            ros.close()
            recorder.close()
    return 0


def _open_recorder(scenario: Scenario, out: Path | None) -> Any:
    """run.mcap under ``out`` (the car's inputs and outputs), or nothing."""

    if out is None:
        return NullRecorder()

    track = load_track(scenario.track, centerline=scenario.centerline)
    recorder = open_recorders(Path(out), rerun=False, mcap=True, every_n=1)
    recorder.begin(StaticScene(
        track_name=track.name, walls=list(track.walls), centerline=track.centerline.points,
        centerline_closed=track.centerline.closed, car=scenario.car, bounds=track.bounds,
        metadata={"scenario": scenario.name, "arm": scenario.arm, "backend": "hardware"},
    ))  # fmt: skip
    return recorder


__all__ = ["build_hardware_stack", "run_hardware"]
