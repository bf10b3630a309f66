"""The thin rclpy layer: ``RosInterface`` on a real ROS 2 node, and ``run_hardware``.

rclpy is imported only inside functions here, so the package imports (and its tests run)
on machines without ROS 2. The node's logic lives in ``node.StackNode``; this module only
maps its small interface onto rclpy:

- scan and odometry subscriptions use the sensor-data QoS profile (best effort, keep
  last) in their own callback group, so converting a scan never holds up control;
- the control timer and the planner timer each get a ``MutuallyExclusiveCallbackGroup``
  and a ``MultiThreadedExecutor`` runs the groups on separate threads;
- the drive publisher is reliable (ackermann_mux's input accepts both);
- time is the node's ROS clock (``use_sim_time`` works as usual);
- Ctrl-C: rclpy's own SIGINT handler would shut the context down before we could send
  the final stop, so it is disabled and the stop is published first, then rclpy is shut
  down.
"""

from __future__ import annotations

import copy
import importlib
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sbamp_twin.errors import HardwareUnavailableError, UserInputError
from sbamp_twin.hardware.convert import RclpyTypes
from sbamp_twin.hardware.node import StackNode
from sbamp_twin.runtime.stack import Stack
from sbamp_twin.scenario import load_scenario
from sbamp_twin.sim.tracks import load_track

if TYPE_CHECKING:
    from sbamp_twin.hardware.config import HardwareConfig
    from sbamp_twin.runtime.config import StackConfig
    from sbamp_twin.scenario import Scenario

RCLPY_MISSING = (
    "ROS 2 (rclpy) not found: source your ROS 2 installation first, "
    "e.g. `source /opt/ros/jazzy/setup.bash`"
)

# While RRT* runs in Python it holds the GIL; a 1 ms switch interval (default 5 ms) lets
# the control thread in within ~1 ms, well inside a 16.7 ms control period.
GIL_SWITCH_INTERVAL_S = 0.001


def require_rclpy() -> Any:
    """Import rclpy or raise ``HardwareUnavailableError`` saying how to source ROS 2."""
    try:
        return importlib.import_module("rclpy")
    except ImportError:
        raise HardwareUnavailableError(RCLPY_MISSING) from None


def message_class(type_name: str) -> type:
    """``"sensor_msgs/msg/LaserScan"`` -> the class ``sensor_msgs.msg.LaserScan``."""
    parts = type_name.split("/")
    if len(parts) != 3:
        raise UserInputError(f"ROS type name {type_name!r} must look like 'pkg/msg/Name'")
    package, kind, name = parts
    try:
        module = importlib.import_module(f"{package}.{kind}")
    except ImportError:
        raise HardwareUnavailableError(
            f"ROS 2 package {package!r} not found: install it (e.g. "
            f"`sudo apt install ros-humble-{package.replace('_', '-')}`) and source ROS 2"
        ) from None
    try:
        return getattr(module, name)
    except AttributeError:
        raise UserInputError(f"ROS package {package!r} has no message {name!r}") from None


class RclpyPublisher:
    def __init__(self, publisher: Any) -> None:
        self._publisher = publisher

    def publish(self, msg: Any) -> None:
        self._publisher.publish(msg)


class RclpyInterface:
    """``node.RosInterface`` on an rclpy node; call ``spin()`` then ``close()``."""

    def __init__(self, node_name: str = "sbamp_twin", *, qos_depth: int = 5) -> None:
        rclpy = require_rclpy()
        # lazy: rclpy is optional (a sourced ROS 2)
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        if not rclpy.ok():
            rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(node_name)
        self._sensor_qos = copy.copy(qos_profile_sensor_data)
        self._sensor_qos.depth = qos_depth
        self._reliable_qos = QoSProfile(depth=qos_depth)
        self._groups = {
            name: MutuallyExclusiveCallbackGroup() for name in ("sensors", "control", "planner")
        }
        self._entities: list[Any] = []  # rclpy needs its subscriptions and timers referenced
        self._executor: Any = None

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def subscribe(
        self, topic: str, msg_type_name: str, callback: Callable[[Any], None], qos: str
    ) -> None:
        profile = self._sensor_qos if qos == "sensor" else self._reliable_qos
        sub = self.node.create_subscription(
            message_class(msg_type_name),
            topic,
            callback,
            profile,
            callback_group=self._groups["sensors"],
        )
        self._entities.append(sub)

    def publisher(self, topic: str, msg_type_name: str) -> RclpyPublisher:
        pub = self.node.create_publisher(message_class(msg_type_name), topic, self._reliable_qos)
        self._entities.append(pub)
        return RclpyPublisher(pub)

    def timer(self, period_s: float, callback: Callable[[], None], group: str) -> None:
        timer = self.node.create_timer(period_s, callback, callback_group=self._groups[group])
        self._entities.append(timer)

    def log(self, level: str, text: str) -> None:
        # One call site per severity: rclpy's logger keys its state by the calling line
        # and raises if one line logs at two severities.
        logger = self.node.get_logger()
        if level == "debug":
            logger.debug(text)
        elif level == "info":
            logger.info(text)
        elif level == "warn":
            logger.warning(text)
        else:
            logger.error(text)

    def spin(self) -> None:
        """Run the callbacks until Ctrl-C (KeyboardInterrupt propagates to the caller)."""
        # lazy: rclpy is optional (a sourced ROS 2)
        from rclpy.executors import MultiThreadedExecutor

        # One thread per callback group is enough; more only add contention for the GIL.
        self._executor = MultiThreadedExecutor(num_threads=len(self._groups))
        self._executor.add_node(self.node)
        self._executor.spin()

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown()


def _raise_keyboard_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def build_hardware_stack(scenario: Scenario) -> tuple[HardwareConfig, StackConfig, Stack]:
    """The scenario's hardware section, stack config and Stack, as the car runs them.

    ``hardware.stale_timeout_s``, when set, replaces ``safety.stale_timeout_s``.
    """
    hw = scenario.hardware
    config = scenario.stack_config()
    if hw.stale_timeout_s is not None:
        config = config.replace(safety=config.safety.replace(stale_timeout_s=hw.stale_timeout_s))
    track = load_track(scenario.track, centerline=scenario.centerline)
    stack = Stack(config, track.centerline, bounds=track.bounds, seed=scenario.seed)
    return hw, config, stack


def run_hardware(scenario: Path | str | Scenario) -> int:
    """Run a scenario's stack on the car until Ctrl-C; returns 0 after a clean stop.

    Accepts a scenario path or an already loaded (e.g. overridden) ``Scenario``. Raises
    ``UserInputError`` (the CLI prints one line and exits 2) for a missing file, a bad
    scenario, or ``HardwareUnavailableError`` when ROS 2 is not sourced. ROS is checked
    before anything heavy is parsed, after checking that the file exists.
    """
    if isinstance(scenario, str | Path):
        path = Path(scenario)
        if not path.is_file():
            raise UserInputError(f"scenario file not found: {path}")
        require_rclpy()
        scenario = load_scenario(path)
    else:
        require_rclpy()

    hw, config, stack = build_hardware_stack(scenario)
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    ros = RclpyInterface(hw.node_name, qos_depth=hw.qos_depth)
    previous_term = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        node = StackNode(
            ros,
            stack,
            hw,
            control_hz=config.control_hz,
            planner_period_s=config.planner_period_s,
            types=RclpyTypes(),
        )
        try:
            ros.spin()
        except KeyboardInterrupt:
            pass
        finally:
            node.shutdown()  # the zero-speed command, while the context is still up
    finally:
        signal.signal(signal.SIGTERM, previous_term)
        ros.close()
    return 0
