"""``run.mcap``: a run as ROS 2 topics (ros2msg schemas, CDR), for Foxglove and ROS 2 tools.

Messages are converted by ``hardware.convert`` (the same code the ROS 2 node uses),
serialized to CDR by rosbags' typestore and written into one plain MCAP file with the
``mcap`` library's writer. Log time = publish time = the sim time of ``set_time``; header
stamps are the messages' own stamps. Frames: ``map`` -> ``base_link`` -> ``laser``.

Serialized messages are buffered and handed to the writer in batches under
``interrupt_deferred``, so a Ctrl-C can never land in the middle of a record.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml

from sbamp_twin.hardware import convert as cv
from sbamp_twin.messages import (
    ControllerState,
    DriveCommand,
    Obstacle,
    OccupancyGrid,
    Odometry,
    PlanResult,
    Pose2D,
    Scan,
    Twist2D,
    Waypoint,
)
from sbamp_twin.params import F1TENTH
from sbamp_twin.recording.base import StaticScene
from sbamp_twin.recording.factory import MCAP_NAME, interrupt_deferred

STRING = "std_msgs/msg/String"

# topic -> ROS type; the paper's nodes' topics, so car logs and sim logs read alike.
TOPICS: dict[str, str] = {
    "/scan": cv.LASER_SCAN,
    "/odom": cv.ODOMETRY,
    "/drive": cv.ACKERMANN_DRIVE_STAMPED,
    "/rrt_path": cv.PATH,
    "/occupancy_grid": cv.OCCUPANCY_GRID,
    "/next_waypoint": cv.POINT_STAMPED,
    "/tf": cv.TF_MESSAGE,
    "/tf_static": cv.TF_MESSAGE,
    "/events": STRING,
}


def _qos_yaml(*, transient_local: bool, reliable: bool = True) -> str:
    """rosbag2's ``offered_qos_profiles`` channel metadata (Humble's numeric YAML form)."""
    forever = {"sec": 2147483647, "nsec": 4294967295}
    zero = {"sec": 0, "nsec": 0}
    profile = {
        "history": 3,  # unknown, as rosbag2 records it
        "depth": 0,
        "reliability": 1 if reliable else 2,
        "durability": 1 if transient_local else 2,  # 1 transient_local, 2 volatile
        "deadline": forever,
        "lifespan": forever,
        "liveliness": 1,
        "liveliness_lease_duration": forever if transient_local else zero,
        "avoid_ros_namespace_conventions": False,
    }
    return yaml.safe_dump([profile], sort_keys=False).strip()


_SIZES = {"<f8": 8, "<f4": 4, "<i4": 4, "<u4": 4}


def _set_path(msg: Any, path: str, value: Any) -> None:
    *parents, leaf = path.split(".")
    for part in parents:
        msg = msg[int(part)] if part.isdigit() else getattr(msg, part)
    setattr(msg, leaf, value)


class _FixedLayoutCdr:
    """Vectorised CDR for a message type whose layout is fixed once its strings are.

    A prototype (built by ``hardware.convert``, so the layout is the real one) is
    serialized once by rosbags with a distinct sentinel in every varying field; the byte
    offset of each field is where its sentinel lands. Encoding N messages is then one
    tiled copy of the template plus one strided write per field. Used for the 100 Hz
    streams (/odom, /tf, /drive); a test checks its bytes equal rosbags' serializer.
    """

    def __init__(self, store: Any, typename: str, prototype: Any, fields: list[tuple[str, str]]):
        for k, (path, dtype) in enumerate(fields):
            _set_path(prototype, path, self._sentinel(k, dtype))
        raw = bytes(store.serialize_cdr(prototype, typename))
        self.template = np.frombuffer(raw, dtype=np.uint8)
        self.fields: list[tuple[int, str]] = []
        for k, (path, dtype) in enumerate(fields):
            needle = np.array([self._sentinel(k, dtype)], dtype=dtype).tobytes()
            if raw.count(needle) != 1:
                raise ValueError(f"cannot locate {typename}.{path} in its CDR template")
            self.fields.append((raw.index(needle), dtype))

    @staticmethod
    def _sentinel(k: int, dtype: str) -> float | int:
        if dtype in ("<i4", "<u4"):
            return 0x5A5A0000 + 17 * k
        return (-3.0e37 if dtype == "<f4" else -7.0e300) * (1.0 + k / 64.0)

    def encode(self, rows: np.ndarray) -> list[bytes]:
        """``rows[:, j]`` holds the values of field j; one CDR payload per row."""
        n = len(rows)
        out = np.tile(self.template, (n, 1))
        for j, (offset, dtype) in enumerate(self.fields):
            size = _SIZES[dtype]
            out[:, offset : offset + size] = (
                rows[:, j].astype(dtype).view(np.uint8).reshape(n, size)
            )
        return [row.tobytes() for row in out]


_STAMP = [("header.stamp.sec", "<i4"), ("header.stamp.nanosec", "<u4")]
_ODOM_FIELDS = [
    *_STAMP,
    ("pose.pose.position.x", "<f8"),
    ("pose.pose.position.y", "<f8"),
    ("pose.pose.orientation.z", "<f8"),
    ("pose.pose.orientation.w", "<f8"),
    ("twist.twist.linear.x", "<f8"),
    ("twist.twist.linear.y", "<f8"),
    ("twist.twist.angular.z", "<f8"),
]
_TF_FIELDS = [
    ("transforms.0.header.stamp.sec", "<i4"),
    ("transforms.0.header.stamp.nanosec", "<u4"),
    ("transforms.0.transform.translation.x", "<f8"),
    ("transforms.0.transform.translation.y", "<f8"),
    ("transforms.0.transform.rotation.z", "<f8"),
    ("transforms.0.transform.rotation.w", "<f8"),
]
_DRIVE_FIELDS = [
    *_STAMP,
    ("drive.steering_angle", "<f4"),
    ("drive.steering_angle_velocity", "<f4"),
    ("drive.speed", "<f4"),
    ("drive.acceleration", "<f4"),
]


def odometry_row(odom: Odometry) -> tuple[float, ...]:
    """The values of ``_ODOM_FIELDS``, computed by the same helpers as ``odometry_to_ros``."""
    sec, nanosec = cv.time_to_stamp(odom.stamp)
    _, _, qz, qw = cv.yaw_to_quaternion(odom.pose.theta)
    tw = odom.twist
    return (sec, nanosec, odom.pose.x, odom.pose.y, qz, qw, tw.vx, tw.vy, tw.omega)


def drive_row(command: DriveCommand) -> tuple[float, ...]:
    """The values of ``_DRIVE_FIELDS`` (as ``drive_to_ros`` sets them)."""
    sec, nanosec = cv.time_to_stamp(command.stamp)
    c = command
    return (sec, nanosec, c.steering_angle, c.steering_angle_velocity, c.speed, c.acceleration)


class McapRecorder:
    """Writes ``run.mcap`` (``path`` may be the file or its directory)."""

    FLUSH_MESSAGES = 512  # pending messages handed to the writer per batch
    FLUSH_BYTES = 4 << 20

    def __init__(self, path: Path, *, every_n: int = 1, chunk_size: int = 1 << 20) -> None:
        from mcap.writer import CompressionType, Writer

        path = Path(path)
        if path.is_dir():
            path = path / MCAP_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.every_n = max(1, int(every_n))
        self.types = cv.RosbagsTypes()
        self._store = self.types.typestore
        self._file: IO[bytes] | None = path.open("wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.LZ4)
        self._writer.start(profile="ros2", library="sbamp-twin")
        self._channels: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        for topic, typename in TOPICS.items():
            if typename not in schema_ids:
                text, _ = self._store.generate_msgdef(typename, ros_version=2)
                schema_ids[typename] = self._writer.register_schema(
                    typename, "ros2msg", text.encode()
                )
            qos = _qos_yaml(transient_local=topic == "/tf_static")
            self._channels[topic] = self._writer.register_channel(
                topic, "cdr", schema_ids[typename], {"offered_qos_profiles": qos}
            )
        self._pending: list[tuple[int, int, bytes]] = []
        # High-rate streams: rows of field values per (topic, frame ids), encoded at flush.
        self._rows: dict[tuple[str, str, str], list[tuple[float, ...]]] = {}
        self._encoders: dict[tuple[str, str, str], _FixedLayoutCdr] = {}
        self._pending_bytes = 0
        self._seq: dict[int, int] = dict.fromkeys(self._channels.values(), 0)
        self._t_ns = 0
        self._t = 0.0
        self._lidar_x = F1TENTH.lidar_x
        self._lidar_z = F1TENTH.lidar_z
        self._n_scans = 0
        self._n_grids = 0
        self.closed = False

    # ------------------------------------------------------------------ plumbing

    def _put(self, topic: str, msg: Any) -> None:
        if self.closed:
            return
        data = bytes(self._store.serialize_cdr(msg, TOPICS[topic]))
        self._pending.append((self._channels[topic], self._t_ns, data))
        self._pending_bytes += len(data)
        if len(self._pending) >= self.FLUSH_MESSAGES or self._pending_bytes >= self.FLUSH_BYTES:
            self.flush()

    def _put_row(self, key: tuple[str, str, str], row: tuple[float, ...]) -> None:
        if self.closed:
            return
        rows = self._rows.get(key)
        if rows is None:
            rows = self._rows[key] = []
        rows.append((self._t_ns, *row))
        if len(rows) >= self.FLUSH_MESSAGES:
            self.flush()

    def _encoder(self, key: tuple[str, str, str]) -> _FixedLayoutCdr:
        enc = self._encoders.get(key)
        if enc is None:
            topic, frame, child = key
            if topic == "/odom":
                proto = cv.odometry_to_ros(
                    self.types, Odometry(0.0, Pose2D(0, 0, 0), Twist2D(), frame, child)
                )
                enc = _FixedLayoutCdr(self._store, TOPICS[topic], proto, _ODOM_FIELDS)
            elif topic == "/tf":
                tf = cv.FrameTransform(0.0, frame, child, Pose2D(0.0, 0.0, 0.0))
                proto = cv.tf_message_to_ros(self.types, [tf])
                enc = _FixedLayoutCdr(self._store, TOPICS[topic], proto, _TF_FIELDS)
            else:
                proto = cv.drive_to_ros(self.types, DriveCommand(0.0, 0.0, 0.0), frame)
                enc = _FixedLayoutCdr(self._store, TOPICS[topic], proto, _DRIVE_FIELDS)
            self._encoders[key] = enc
        return enc

    def flush(self) -> None:
        """Hand the pending messages to the MCAP writer (chunks go to disk as they fill)."""
        if not (self._pending or self._rows) or self._file is None:
            return
        with interrupt_deferred():
            pending, self._pending, self._pending_bytes = self._pending, [], 0
            rows, self._rows = self._rows, {}
            for key, values in rows.items():
                a = np.asarray(values, dtype=np.float64)
                channel = self._channels[key[0]]
                payloads = self._encoder(key).encode(a[:, 1:])
                pending.extend(
                    zip(
                        [channel] * len(a), a[:, 0].astype(np.int64).tolist(), payloads, strict=True
                    )
                )
            for channel, t_ns, data in pending:
                seq = self._seq[channel]
                self._seq[channel] = seq + 1
                self._writer.add_message(channel, t_ns, data, t_ns, seq)

    # ------------------------------------------------------------------ Recorder

    def begin(self, scene: StaticScene) -> None:
        self._lidar_x = scene.car.lidar_x
        self._lidar_z = scene.car.lidar_z
        if self._file is None:
            return
        with interrupt_deferred():
            meta = {"track_name": scene.track_name, **scene.metadata}
            self._writer.add_metadata("sbamp_twin.scene", {k: str(v) for k, v in meta.items()})
        laser = cv.FrameTransform(
            self._t, "base_link", "laser", Pose2D(self._lidar_x, 0.0, 0.0), self._lidar_z
        )
        self._put("/tf_static", cv.tf_message_to_ros(self.types, [laser]))

    def set_time(self, t: float, step: int) -> None:
        self._t = float(t)
        self._t_ns = max(0, cv.time_to_ns(t))

    def log_truth(self, pose: Pose2D, speed: float, steering: float) -> None:
        """Ground truth has no topic on the car; /tf comes from odometry as it would there."""

    def log_odometry(self, odom: Odometry) -> None:
        # Equivalent to _put(odometry_to_ros(odom)) and _put(tf_message_to_ros([map ->
        # base_link])), batched: see _FixedLayoutCdr.
        row = odometry_row(odom)
        self._put_row(("/odom", odom.frame_id, odom.child_frame_id), row)
        self._put_row(("/tf", odom.frame_id, odom.child_frame_id), row[:6])

    def log_scan(self, scan: Scan, laser_pose: Pose2D) -> None:
        self._n_scans += 1
        if (self._n_scans - 1) % self.every_n == 0:
            self._put("/scan", cv.scan_to_ros(self.types, scan))

    def log_grid(self, grid: OccupancyGrid) -> None:
        self._n_grids += 1
        if (self._n_grids - 1) % self.every_n == 0:
            self._put("/occupancy_grid", cv.grid_to_ros(self.types, grid))

    def log_waypoint(self, waypoint: Waypoint) -> None:
        self._put("/next_waypoint", cv.waypoint_to_ros(self.types, waypoint))

    def log_plan(self, result: PlanResult) -> None:
        if result.path is not None:
            self._put("/rrt_path", cv.path_to_ros(self.types, result.path))

    def log_command(self, command: DriveCommand, state: ControllerState) -> None:
        self._put_row(("/drive", "base_link", ""), drive_row(command))

    def log_obstacles(self, obstacles: list[Obstacle]) -> None:
        """Run-time obstacles have no topic of the paper's nodes; the .rrd shows them."""

    def log_event(self, kind: str, text: str) -> None:
        self._put("/events", self.types.new(STRING, data=f"{kind}: {text}"))

    def log_scalars(self, values: dict[str, float]) -> None:
        """Scalars go to the .rrd and metrics.json, not to ROS topics."""

    def close(self) -> None:
        """Flush and write the summary and footer; safe to call twice or during Ctrl-C."""
        if self.closed:
            return
        # One deferred block around everything: a Ctrl-C during close is delivered after
        # the footer is written (nested deferrals forward to this one).
        with interrupt_deferred():
            try:
                self.flush()
                if self._file is not None:
                    try:
                        self._writer.finish()
                    finally:
                        self._file.close()
                        self._file = None
            finally:
                self.closed = True


__all__ = ["TOPICS", "McapRecorder"]
