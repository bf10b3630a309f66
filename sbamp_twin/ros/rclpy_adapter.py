"""The thin rclpy layer: the one module that imports rclpy (lazily, inside functions).

``RclpyInterface`` implements the small ``RosInterface`` both nodes are written against
(``hardware.node.StackNode``, the stack on the car; ``bridge.node.CarNode``, the twin as a
car), so their logic runs and is tested without ROS too:

- subscriptions take a QoS name: "sensor" (best effort, the sensor-data profile) or
  "reliable"; publishers are "reliable" or "latched" (reliable + transient local, for
  ``/map`` and ``/tf_static``); all with the configured depth (``ros.topics`` says why);
- threads: sensor callbacks and "control" timers run on one ``SingleThreadedExecutor``
  thread (all short); a "planner" timer only wakes a worker thread of its own, which runs
  the long callback, so RRT* never holds up control. rclpy's ``MultiThreadedExecutor``
  was measured here to cost control ticks: its Python wait loop competes for the GIL with
  the callbacks it dispatches (a bare 60 Hz timer on a 100 Hz ``/clock`` with a 100 Hz
  subscription: 54 Hz multi-threaded, 60 Hz single-threaded; 43 vs 58.6 Hz with a busy
  Python thread beside it);
- time is the node's ROS clock; ``use_sim_time`` follows ``/clock`` when asked;
- Ctrl-C: rclpy's own SIGINT handler would shut the context down before a node could send
  its final stop, so it is disabled; the caller publishes the stop, then ``close()``.
"""

from __future__ import annotations

import copy
import importlib
import threading
import time
from collections.abc import Callable
from typing import Any

from sbamp_twin.errors import HardwareUnavailableError, UserInputError
from sbamp_twin.ros.build_msgs import ensure_ros_messages

RCLPY_MISSING = (
    "ROS 2 (rclpy) not found: `pip install 'sbamp-twin[ros]' && sbamp-twin setup-ros`, "
    "or on the car `source /opt/ros/jazzy/setup.bash`"
)


def require_rclpy() -> Any:
    """Import rclpy or raise ``HardwareUnavailableError`` saying how to get ROS 2."""
    try:
        return importlib.import_module("rclpy")
    except ImportError:
        raise HardwareUnavailableError(RCLPY_MISSING) from None


def require_ros_messages() -> None:
    """rclpy, then ackermann_msgs and tf2_msgs (built once from cache when missing)."""
    require_rclpy()

    ensure_ros_messages()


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
            f"ROS 2 package {package!r} not found: run `sbamp-twin setup-ros` (ackermann_msgs, "
            f"tf2_msgs) or install ros-jazzy-{package.replace('_', '-')}"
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

    def subscribers(self) -> int:
        return int(self._publisher.get_subscription_count())


class RclpyInterface:
    """``RosInterface`` on an rclpy node; ``spin()`` (or ``spin_in_background()``), then
    ``close()``."""

    def __init__(
        self, node_name: str = "sbamp_twin", *, qos_depth: int = 10, use_sim_time: bool = False
    ) -> None:
        rclpy = require_rclpy()
        # lazy: rclpy is optional (the ros extra or a sourced ROS 2)
        from rclpy.parameter import Parameter
        from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        if not rclpy.ok():
            rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(
            node_name,
            parameter_overrides=[Parameter("use_sim_time", value=use_sim_time)],
        )
        self._sensor_qos = copy.copy(qos_profile_sensor_data)
        self._sensor_qos.depth = qos_depth
        self._reliable_qos = QoSProfile(depth=qos_depth)
        self._latched_qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._workers: list[_Worker] = []  # one per "planner" timer
        self._entities: list[Any] = []  # rclpy needs its subscriptions and timers referenced
        self._executor: Any = None
        self._thread: threading.Thread | None = None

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
        )
        self._entities.append(sub)

    def publisher(self, topic: str, msg_type_name: str, qos: str = "reliable") -> RclpyPublisher:
        profile = self._latched_qos if qos == "latched" else self._reliable_qos
        pub = self.node.create_publisher(message_class(msg_type_name), topic, profile)
        self._entities.append(pub)
        return RclpyPublisher(pub)

    def timer(self, period_s: float, callback: Callable[[], None], group: str) -> None:
        """A timer on the node's clock; a "planner" one runs ``callback`` on its own worker
        thread (see the module doc), any other on the executor thread."""
        if group == "planner":
            worker = _Worker(callback, f"{self.node.get_name()}-planner",
                             lambda text: self.log("error", text))
            self._workers.append(worker)
            if self._executor is not None:  # already spinning
                worker.start()
            callback = worker.wake
        timer = self.node.create_timer(period_s, callback)
        self._entities.append(timer)

    def topic_types(self, topic: str) -> list[str]:
        """The types the graph currently knows for ``topic`` (empty if none)."""
        for name, types in self.node.get_topic_names_and_types():
            if name == topic:
                return list(types)
        return []

    def publishers_of(self, topic: str) -> int:
        return int(self.node.count_publishers(topic))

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

    def _make_executor(self) -> Any:
        # lazy: rclpy is optional (the ros extra or a sourced ROS 2)
        from rclpy.executors import SingleThreadedExecutor

        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        for worker in self._workers:
            worker.start()
        return self._executor

    def spin(self) -> None:
        """Run the callbacks until Ctrl-C (KeyboardInterrupt propagates to the caller)."""
        self._make_executor().spin()

    def spin_in_background(self) -> None:
        """Run the callbacks on a daemon thread (the caller keeps its own loop)."""
        executor = self._make_executor()
        self._thread = threading.Thread(target=executor.spin, name="rclpy", daemon=True)
        self._thread.start()

    def wait_for_publishers(self, topic: str, timeout_s: float) -> bool:
        """Wait (wall time) until someone publishes ``topic``; False after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.publishers_of(topic) > 0:
                return True
            time.sleep(0.02)
        return False

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for worker in self._workers:
            worker.stop(timeout_s=2.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown()


class _Worker:
    """Runs one callback on its own thread each time it is woken. Wakes while it runs
    coalesce into one more run right after (as an rclpy timer that fell behind fires
    once, not once per missed period)."""

    def __init__(self, callback: Callable[[], None], name: str,
                 on_error: Callable[[str], None]) -> None:
        self._callback, self._on_error = callback, on_error
        self._wake = threading.Event()
        self._stopping = False
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)

    def start(self) -> None:
        if not self._thread.is_alive():
            self._thread.start()

    def wake(self) -> None:
        self._wake.set()

    def stop(self, timeout_s: float) -> None:
        self._stopping = True
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout=timeout_s)

    def _loop(self) -> None:
        while True:
            self._wake.wait()
            self._wake.clear()
            if self._stopping:
                return
            try:
                self._callback()
            except Exception as exc:  # the thread must outlive a failing cycle
                self._on_error(f"{self._thread.name} callback failed: {exc!r}")


__all__ = [
    "RCLPY_MISSING",
    "RclpyInterface",
    "RclpyPublisher",
    "message_class",
    "require_rclpy",
    "require_ros_messages",
]
