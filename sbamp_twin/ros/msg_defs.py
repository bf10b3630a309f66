"""ROS 2 message types: where a type name like ``"sensor_msgs/msg/LaserScan"`` resolves.

- ``ACKERMANN_DRIVE``, ``ACKERMANN_DRIVE_STAMPED``, ``TF_MESSAGE``: .msg text of the
  packages the ROS 2 package index lacks (``ros.build_msgs`` builds them from it).
- ``EXTRA_MSG_DEFS``: definitions rosbags' built-in typestores do not ship. ackermann_msgs
  is what the F1/10 car's ackermann_mux consumes on ``/drive``; the text is the public
  ``.msg`` definition (field names, types and order are what make the CDR bytes match),
  kept as Python strings so it ships without package-data configuration.
- ``MessageTypes``: the factory protocol ``ros.convert`` builds messages through, with
  one implementation over a rosbags Typestore and one over rclpy's generated modules.
"""

from __future__ import annotations

import array
import functools
import importlib
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from sbamp_twin.errors import UserInputError

ACKERMANN_DRIVE = """\
float32 steering_angle
float32 steering_angle_velocity
float32 speed
float32 acceleration
float32 jerk
"""

ACKERMANN_DRIVE_STAMPED = """\
std_msgs/Header header
AckermannDrive drive
"""

# tf2_msgs is in rosbags' typestores already; the text is here for building the package
# (``ros.build_msgs``) where the ROS 2 package index has no wheel of it.
TF_MESSAGE = """\
geometry_msgs/TransformStamped[] transforms
"""

# Type name -> .msg text, in dependency order (a type after the types it uses).
EXTRA_MSG_DEFS: dict[str, str] = {
    "ackermann_msgs/msg/AckermannDrive": ACKERMANN_DRIVE,
    "ackermann_msgs/msg/AckermannDriveStamped": ACKERMANN_DRIVE_STAMPED,
}


class MessageTypes(Protocol):
    """Builds ROS messages of one Python ROS library."""

    def new(self, typename: str, **fields: Any) -> Any:
        """An instance of ``typename`` (e.g. ``"std_msgs/msg/Header"``) with ``fields``."""
        ...

    def float32_seq(self, values: ArrayLike) -> Any:
        """A ``float32[]`` field value."""
        ...

    def int8_seq(self, values: ArrayLike) -> Any:
        """An ``int8[]`` field value."""
        ...

    def float64_fixed(self, values: ArrayLike) -> Any:
        """A fixed-size ``float64[N]`` field value (covariances)."""
        ...


@functools.cache
def ros2_typestore() -> Any:
    """rosbags' ROS 2 Humble typestore with ackermann_msgs registered (cached)."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for name, text in EXTRA_MSG_DEFS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


class RosbagsTypes:
    """``MessageTypes`` over a rosbags Typestore (dataclasses; arrays are numpy)."""

    def __init__(self, typestore: Any | None = None) -> None:
        self.typestore = typestore if typestore is not None else ros2_typestore()
        self._classes: dict[str, Any] = {}

    def new(self, typename: str, **fields: Any) -> Any:
        cls = self._classes.get(typename)
        if cls is None:
            try:
                cls = self.typestore.types[typename]
            except KeyError:
                raise UserInputError(
                    f"ROS message type {typename!r} is not in the rosbags typestore; "
                    "register its .msg text with get_types_from_msg + typestore.register"
                ) from None
            self._classes[typename] = cls
        return cls(**fields)

    def float32_seq(self, values: ArrayLike) -> Any:
        return np.ascontiguousarray(values, dtype=np.float32).reshape(-1)

    def int8_seq(self, values: ArrayLike) -> Any:
        return np.ascontiguousarray(values, dtype=np.int8).reshape(-1)

    def float64_fixed(self, values: ArrayLike) -> Any:
        return np.ascontiguousarray(values, dtype=np.float64).reshape(-1)


class RclpyTypes:
    """``MessageTypes`` over rclpy's generated message modules, imported lazily.

    rclpy's setters accept ``array.array`` of the matching typecode for sequences of
    numbers (a numpy array is rejected), and numpy arrays for fixed-size arrays.
    """

    def __init__(self) -> None:
        self._classes: dict[str, Any] = {}

    def new(self, typename: str, **fields: Any) -> Any:
        cls = self._classes.get(typename)
        if cls is None:
            package, kind, name = typename.split("/")
            try:
                module = importlib.import_module(f"{package}.{kind}")
            except ImportError:
                raise UserInputError(
                    f"ROS 2 package {package!r} is not importable: source your ROS 2 "
                    f"workspace (e.g. `source /opt/ros/jazzy/setup.bash`) and install "
                    f"ros-<distro>-{package.replace('_', '-')}"
                ) from None
            cls = getattr(module, name)
            self._classes[typename] = cls
        return cls(**fields)

    def float32_seq(self, values: ArrayLike) -> Any:
        out = array.array("f")
        out.frombytes(np.ascontiguousarray(values, dtype=np.float32).reshape(-1).tobytes())
        return out

    def int8_seq(self, values: ArrayLike) -> Any:
        out = array.array("b")
        out.frombytes(np.ascontiguousarray(values, dtype=np.int8).reshape(-1).tobytes())
        return out

    def float64_fixed(self, values: ArrayLike) -> Any:
        return np.ascontiguousarray(values, dtype=np.float64).reshape(-1)


__all__ = [
    "ACKERMANN_DRIVE",
    "ACKERMANN_DRIVE_STAMPED",
    "EXTRA_MSG_DEFS",
    "TF_MESSAGE",
    "MessageTypes",
    "RclpyTypes",
    "RosbagsTypes",
    "ros2_typestore",
]
