"""The writing side of ``run.mcap``: a ``McapBatch`` of buffered rows to CDR messages.

``McapRecorder`` fills a batch in the run's thread; ``McapWriter.write`` encodes it and
hands it to ``McapBatchWriter``, in the run's thread or in the writer process
(``writer_host``): the same code either way, so the file is too. Message layouts come from
``ros.convert`` (the same code the ROS 2 node uses): each topic's CDR bytes are a template
built from a converted prototype (``ros.cdr``, built once per process and layout), so the
high-rate streams (/odom, /tf, /drive, /next_waypoint, /scan, /rrt_path) are encoded per
batch, as arrays of payload rows; grids and events (rare) one by one.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np
import yaml

from sbamp_twin.messages import (
    DriveCommand,
    OccupancyGrid,
    Odometry,
    Pose2D,
    Scan,
    Twist2D,
    Waypoint,
)
from sbamp_twin.messages import Path as PlanPath
from sbamp_twin.recording.mcap_writer import McapBatchWriter
from sbamp_twin.ros import convert as cv
from sbamp_twin.ros.cdr import FixedLayoutCdr, serialize_cdr

STRING = "std_msgs/msg/String"

# Sim time 0 in the file: 2000-01-01T00:00:00Z (whole seconds, so stamps shift exactly).
SIM_EPOCH_S = 946_684_800
SIM_EPOCH_UTC = "2000-01-01T00:00:00Z"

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


@functools.cache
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


_WAYPOINT_FIELDS = [*_STAMP, ("point.x", "<f8"), ("point.y", "<f8")]
_SCAN_FIELDS = [
    *_STAMP,
    ("angle_min", "<f4"),
    ("angle_max", "<f4"),
    ("angle_increment", "<f4"),
    ("time_increment", "<f4"),
    ("scan_time", "<f4"),
    ("range_min", "<f4"),
    ("range_max", "<f4"),
]
_GRID_FIELDS = [
    *_STAMP,
    ("info.map_load_time.sec", "<i4"),
    ("info.map_load_time.nanosec", "<u4"),
    ("info.resolution", "<f4"),
    ("info.origin.position.x", "<f8"),
    ("info.origin.position.y", "<f8"),
    ("info.origin.orientation.z", "<f8"),
    ("info.origin.orientation.w", "<f8"),
]
_POSE_FIELDS = [
    ("header.stamp.sec", "<i4"),
    ("header.stamp.nanosec", "<u4"),
    ("pose.position.x", "<f8"),
    ("pose.position.y", "<f8"),
    ("pose.orientation.z", "<f8"),
    ("pose.orientation.w", "<f8"),
]
_NS = 1_000_000_000
_DRIVE_KEY = ("/drive", "base_link", "")


def _stamp_columns(stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised ``convert.time_to_stamp`` (same rounding: half to even on t * 1e9)."""
    ns = np.rint(np.asarray(stamps, dtype=np.float64) * 1e9).astype(np.int64)
    return ns // _NS, ns % _NS


def _log_times(seconds: object, epoch_ns: np.uint64) -> np.ndarray:
    """MCAP log times (ns, epoch added) of sim times in seconds (negative ones clamp to 0)."""
    t = np.asarray(seconds, dtype=np.float64)
    return np.maximum(np.rint(t * 1e9), 0).astype(np.uint64) + epoch_ns


# Fixed-layout encoders by (topic, frame ids, sizes): the same for every recorder (the
# templates come from the same message definitions), so a process builds each once.
_ENCODERS: dict[tuple[str, ...], FixedLayoutCdr] = {}
_ENCODERS_MAX = 1024  # paths of many lengths: a bound on what the cache holds


# Rows of the fixed-layout streams, per topic: log time, stamp, the fields (float64).
ROW_WIDTHS = {"/odom": 9, "/drive": 6, "/next_waypoint": 4}
SCAN_ROW_WIDTH = 9  # log time, stamp, angle_min ... range_max


@dataclass
class McapBatch:
    """What ``McapRecorder`` buffered since its last flush."""

    # (topic, log time s, message): an event's text (/events) or an OccupancyGrid
    messages: list[tuple[str, float, str | OccupancyGrid]] = field(default_factory=list)
    # (topic, frame id, child frame id) -> rows (float64 bytes, ``ROW_WIDTHS``)
    rows: dict[tuple[str, str, str], bytes] = field(default_factory=dict)
    # (frame id, beam count) -> (rows (float64 bytes, ``SCAN_ROW_WIDTH``), (S, B) ranges)
    scans: dict[tuple[str, int], tuple[bytes, np.ndarray]] = field(default_factory=dict)
    # (frame id, length n) -> (rows of log time, stamp; every path's n points (x, y)),
    # float64 bytes
    paths: dict[tuple[str, int], tuple[bytes, bytes]] = field(default_factory=dict)


class McapWriter:
    """Writes ``path`` (a ROS 2 ``.mcap`` file) from the batches it is given."""

    def __init__(self, path: str | Path, *, chunk_size: int = 1 << 20,
                 epoch_s: int = SIM_EPOCH_S, compression: str = "zstd") -> None:
        self.types = cv.RosbagsTypes()
        self._store = self.types.typestore
        self.epoch_s = int(epoch_s)
        self._epoch_ns = self.epoch_s * _NS
        self._file: IO[bytes] | None = Path(path).open("wb")
        self._writer = McapBatchWriter(
            self._file,
            profile="ros2",
            library="sbamp-twin",
            chunk_size=chunk_size,
            compression=compression,
        )
        self._channels: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        for topic, typename in TOPICS.items():
            if typename not in schema_ids:
                text, _ = self._store.generate_msgdef(typename, ros_version=2)
                schema_ids[typename] = self._writer.add_schema(typename, "ros2msg", text.encode())
            qos = _qos_yaml(transient_local=topic == "/tf_static")
            self._channels[topic] = self._writer.add_channel(
                topic, "cdr", schema_ids[typename], {"offered_qos_profiles": qos}
            )
        self._first: list[tuple[int, float, bytes]] = []  # written with the first batch

    def begin(self, meta: dict[str, str], t: float, lidar_x: float, lidar_z: float) -> None:
        """The scene's and the clock's metadata, and /tf_static (base_link -> laser)."""
        self._writer.add_metadata("sbamp_twin.scene", meta)
        self._writer.add_metadata(
            "sbamp_twin.time",
            {
                "epoch_unix_s": str(self.epoch_s),
                "epoch_utc": SIM_EPOCH_UTC if self.epoch_s == SIM_EPOCH_S else "",
                "meaning": "header stamps and log times = sim time + epoch_unix_s",
            },
        )
        laser = cv.FrameTransform(self.epoch_s + t, "base_link", "laser",
                                  Pose2D(lidar_x, 0.0, 0.0), lidar_z)
        msg = cv.tf_message_to_ros(self.types, [laser])
        self._first.append((self._channels["/tf_static"], t,
                            serialize_cdr(self._store, msg, TOPICS["/tf_static"])))

    def _stamp(self, t: float) -> tuple[int, int]:
        """A message stamp (sec, nanosec) for sim time ``t``, epoch added exactly."""
        sec, nanosec = cv.time_to_stamp(t)
        return sec + self.epoch_s, nanosec

    def _encoder(self, key: tuple[str, ...]) -> FixedLayoutCdr:
        enc = _ENCODERS.get(key)
        if enc is None:
            if len(_ENCODERS) >= _ENCODERS_MAX:
                _ENCODERS.clear()
            enc = _ENCODERS[key] = self._build_encoder(key)
        return enc

    def _build_encoder(self, key: tuple[str, ...]) -> FixedLayoutCdr:
        topic, frame, child = key[:3]
        t, store = self.types, self._store
        if topic == "/odom":
            proto = cv.odometry_to_ros(t, Odometry(0.0, Pose2D(0, 0, 0), Twist2D(), frame, child))
            return FixedLayoutCdr(store, TOPICS[topic], proto, _ODOM_FIELDS)
        if topic == "/tf":
            proto = cv.tf_message_to_ros(t, [cv.FrameTransform(0.0, frame, child, Pose2D(0, 0, 0))])
            return FixedLayoutCdr(store, TOPICS[topic], proto, _TF_FIELDS)
        if topic == "/drive":
            proto = cv.drive_to_ros(t, DriveCommand(0.0, 0.0, 0.0), frame)
            return FixedLayoutCdr(store, TOPICS[topic], proto, _DRIVE_FIELDS)
        if topic == "/next_waypoint":
            proto = cv.waypoint_to_ros(t, Waypoint(0.0, 0.0, 0.0, 0, frame_id=frame))
            return FixedLayoutCdr(store, TOPICS[topic], proto, _WAYPOINT_FIELDS)
        n = int(key[3])
        if topic == "/scan":
            ranges = np.zeros(n, dtype=np.float32)
            proto = cv.scan_to_ros(t, Scan(0.0, 0.0, 0.0, 0.0, 1.0, ranges, frame_id=frame))
            return FixedLayoutCdr(store, TOPICS[topic], proto, _SCAN_FIELDS, [("ranges", "<f4", n)])
        if topic == "/occupancy_grid":
            h, w = int(key[3]), int(key[4])
            grid = OccupancyGrid(0.0, 1.0, Pose2D(0, 0, 0), np.zeros((h, w), np.int8), frame)
            proto = cv.grid_to_ros(t, grid)
            return FixedLayoutCdr(
                store, TOPICS[topic], proto, _GRID_FIELDS, [("data", "i1", h * w)]
            )
        # /rrt_path with n poses
        path = PlanPath(0.0, np.zeros((n, 2)), frame_id=frame)
        proto = cv.path_to_ros(t, path)
        fields = list(_STAMP)
        for k in range(n):
            fields += [(f"poses.{k}.{p}", d) for p, d in _POSE_FIELDS]
        return FixedLayoutCdr(store, TOPICS[topic], proto, fields)

    def write(self, b: McapBatch) -> None:
        """Encode a batch and hand it to the file writer as one block of records (the
        fixed-layout streams as blocks of payload rows, no bytes object per message)."""
        if self._file is None:
            return
        pending, self._first = self._first, []
        for topic, t, msg in b.messages:
            if isinstance(msg, OccupancyGrid):
                data = self._grid_cdr(msg)
            else:
                data = serialize_cdr(self._store, self.types.new(STRING, data=msg), STRING)
            pending.append((self._channels[topic], t, data))
        epoch = np.uint64(self._epoch_ns)
        channels = np.array([c for c, _, _ in pending], dtype=np.int64)
        times = _log_times([t for _, t, _ in pending], epoch)
        blocks: list[tuple[int, np.ndarray, np.ndarray]] = []
        for key, data in b.rows.items():
            a = np.frombuffer(data, dtype=np.float64).reshape(-1, ROW_WIDTHS[key[0]])
            sec, nanosec = _stamp_columns(a[:, 1])
            fields = np.column_stack((sec + self.epoch_s, nanosec, a[:, 2:]))
            t_ns = _log_times(a[:, 0], epoch)
            payload = self._encoder(key).encode_rows(fields)
            blocks.append((self._channels[key[0]], t_ns, payload))
            if key[0] == "/odom":  # map -> base_link: the pose columns of /odom
                tf = self._encoder(("/tf", *key[1:])).encode_rows(fields[:, :6])
                blocks.append((self._channels["/tf"], t_ns, tf))
        for (frame, n), (data, ranges) in b.scans.items():
            a = np.frombuffer(data, dtype=np.float64).reshape(-1, SCAN_ROW_WIDTH)
            sec, nanosec = _stamp_columns(a[:, 1])
            fields = np.column_stack((sec + self.epoch_s, nanosec, a[:, 2:]))
            enc = self._encoder(("/scan", frame, "", str(n)))
            blocks.append((self._channels["/scan"], _log_times(a[:, 0], epoch),
                           enc.encode_rows(fields, [ranges])))
        blocks += [self._path_block(frame, n, *batch) for (frame, n), batch in b.paths.items()]
        self._writer.write_blocks(channels, times, [p for _, _, p in pending], blocks)

    def _grid_cdr(self, grid: OccupancyGrid) -> bytes:
        h, w = grid.data.shape
        enc = self._encoder(("/occupancy_grid", grid.frame_id, "", str(h), str(w)))
        sec, nanosec = self._stamp(grid.stamp)
        _, _, qz, qw = cv.yaw_to_quaternion(grid.origin.theta)
        o = grid.origin
        values = (sec, nanosec, sec, nanosec, grid.resolution, o.x, o.y, qz, qw)
        return enc.encode_with_tail(values, grid.data)

    def _path_block(self, frame: str, n: int, rows: bytes,
                    points: bytes) -> tuple[int, np.ndarray, np.ndarray]:
        """/rrt_path messages of ``n`` poses: what path_to_ros gives (each pose facing the
        next waypoint, yaw_to_quaternion's math per pose), as payload rows."""
        a = np.frombuffer(rows, dtype=np.float64).reshape(-1, 2)  # log time, stamp
        m = len(a)
        pts = np.frombuffer(points, dtype=np.float64).reshape(m, n, 2)
        sec, nanosec = _stamp_columns(a[:, 1])
        sec = sec + self.epoch_s
        yaw = np.zeros((m, n))
        if n >= 2:  # _path_headings, per path: along the segment leaving each point
            d = np.diff(pts, axis=1)
            yaw[:, :-1] = np.arctan2(d[..., 1], d[..., 0])
            yaw[:, -1] = yaw[:, -2]
        half = (0.5 * yaw).ravel().tolist()
        values = np.empty((m, n, 6))
        values[:, :, 0] = sec[:, None]
        values[:, :, 1] = nanosec[:, None]
        values[:, :, 2:4] = pts
        values[:, :, 4] = np.reshape([math.sin(h) for h in half], (m, n))
        values[:, :, 5] = np.reshape([math.cos(h) for h in half], (m, n))
        fields = np.column_stack((sec, nanosec, values.reshape(m, 6 * n)))
        enc = self._encoder(("/rrt_path", frame, "", str(n)))
        times = _log_times(a[:, 0], np.uint64(self._epoch_ns))
        return self._channels["/rrt_path"], times, enc.encode_rows(fields)

    def close(self) -> None:
        """Write what is left, the summary and the footer."""
        if self._file is None:
            return
        try:
            if self._first:
                self.write(McapBatch())
            self._writer.finish()
        finally:
            self._file.close()
            self._file = None


__all__ = ["SIM_EPOCH_S", "SIM_EPOCH_UTC", "TOPICS", "McapBatch", "McapWriter"]
