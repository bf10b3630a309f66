"""``run.mcap``: a run as ROS 2 topics (ros2msg schemas, CDR), for Foxglove and ROS 2 tools.

Message layouts come from ``ros.convert`` (the same code the ROS 2 node uses): each
topic's CDR bytes are a template built from a converted prototype (``ros.cdr``, built
once per process and layout), so a message costs a few array writes, and the high-rate
streams (/odom, /tf, /drive, /next_waypoint, /scan) are buffered as rows of numbers (and
ranges) and encoded per batch, as arrays of payload rows. Batches go to
``McapBatchWriter`` (one plain MCAP file, LZ4 chunks, full summary and indexes). A test
checks every recorded message against rosbags' serializer of ``convert``'s message.
Log time = publish time = the sim time of ``set_time``; header stamps are the messages'
own stamps; both are shifted by a fixed epoch (``SIM_EPOCH_S``, 2000-01-01T00:00:00Z, stated
in the file's ``sbamp_twin.time`` metadata), so Foxglove and Rerun show a date users
recognise and a clock that reads sim time, and the stamps stay deterministic. Frames:
``map`` -> ``base_link`` -> ``laser``. Chunks are zstd-compressed (occupancy grids shrink
3x more than with LZ4; Foxglove, rosbags and the mcap library all read zstd).

Batches are written under ``interrupt_deferred``, so a Ctrl-C can never land in the
middle of a record.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml

from sbamp_twin.interrupts import interrupt_deferred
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
from sbamp_twin.messages import Path as PlanPath
from sbamp_twin.params import F1TENTH
from sbamp_twin.recording.base import MCAP_NAME, GridSource, StaticScene, grid_period
from sbamp_twin.recording.mcap_writer import McapBatchWriter
from sbamp_twin.recording.run_name import recording_name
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


class McapRecorder:
    """Writes ``run.mcap`` (``path`` may be the file or its directory)."""

    # Buffered messages (all topics) per batch, ~7 s of sim time: bigger batches cost no
    # less per message, and they leave the writer thread's compression to the close,
    # which a run then waits for (the writer cuts chunks at chunk_size either way).
    FLUSH_MESSAGES = 2048
    # calls that record nothing here (MultiRecorder skips them): no topic on the car
    IGNORED_CALLS = frozenset({"log_truth", "log_obstacles", "log_scalars"})
    FLUSH_BYTES = 8 << 20
    PLAIN_SET_TIME = True  # set_time only stores t and step (see MultiRecorder)

    def __init__(
        self,
        path: Path,
        *,
        every_n: int = 1,
        chunk_size: int = 1 << 20,
        epoch_s: int = SIM_EPOCH_S,
        compression: str = "zstd",
        full_rate: bool = False,
        grid_period_s: float = 1.0,
    ) -> None:
        """``epoch_s`` (whole Unix seconds) is added to every stamp and log time (0: raw sim
        time); ``compression`` is the chunks' ("zstd", "lz4" or ""). Every message is
        recorded (a replay needs every scan and odometry) except occupancy grids: unless
        ``full_rate``, a changed grid waits until ``grid_period_s`` of sim time has passed
        since the last one (the latest waiting grid is written then, or at close), as
        map servers publish maps; the planner's 4 Hz grids were 2/3 of the file. Maps of
        more than ``base.GRID_CELLS_PER_S`` cells wait longer (``base.grid_period``), the
        first grid after an event does not wait, and grids offered with ``log_grid_from``
        are built only when written."""
        path = Path(path)
        if path.is_dir():
            path = path / MCAP_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.every_n = max(1, int(every_n))
        self.types = cv.RosbagsTypes()
        self._store = self.types.typestore
        self._file: IO[bytes] | None = path.open("wb")
        self.epoch_s = int(epoch_s)
        self._epoch_ns = self.epoch_s * _NS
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
        # Encoded messages (channel, log time s, payload), and rows of the fixed-layout
        # streams per (topic, frame ids): (log time s, stamp s, field values...).
        self._pending: list[tuple[int, float, bytes]] = []
        self._rows: dict[tuple[str, str, str], list[tuple[float, ...]]] = {}
        # paths per (frame id, length): (log time, stamp, points)
        self._paths: dict[tuple[str, int], list[tuple[float, float, np.ndarray]]] = {}
        # scans per (frame id, beam count): (row of log time, stamp, fields..., ranges)
        self._scans: dict[tuple[str, int], list[tuple[tuple[float, ...], np.ndarray]]] = {}
        self._n_buffered = 0
        self._pending_bytes = 0
        self._t = 0.0
        self._step = 0
        self._lidar_x = F1TENTH.lidar_x
        self._lidar_z = F1TENTH.lidar_z
        self._n_scans = 0
        self._n_grids = 0
        self.full_rate = bool(full_rate)
        self.grid_period_s = 0.0 if full_rate else float(grid_period_s)
        self._grid_cells = 0  # of the last grid built: big maps are recorded less often
        self._last_grid_t = -math.inf
        self._held_grid: tuple[float, bytes] | None = None  # (log time, CDR) not yet written
        self._held_source: GridSource | None = None  # newest grid offered, not yet built
        self.closed = False

    # ------------------------------------------------------------------ plumbing

    def _count(self, nbytes: int = 0) -> None:
        self._n_buffered += 1
        self._pending_bytes += nbytes
        if self._n_buffered >= self.FLUSH_MESSAGES or self._pending_bytes >= self.FLUSH_BYTES:
            self.flush()

    def _put(self, topic: str, msg: Any) -> None:
        """A message serialized field by field (rare topics: /events, /tf_static)."""
        if self.closed:
            return
        self._put_bytes(topic, serialize_cdr(self._store, msg, TOPICS[topic]))

    def _stamp(self, t: float) -> tuple[int, int]:
        """A message stamp (sec, nanosec) for sim time ``t``, epoch added exactly."""
        sec, nanosec = cv.time_to_stamp(t)
        return sec + self.epoch_s, nanosec

    def _put_bytes(self, topic: str, data: bytes) -> None:
        self._pending.append((self._channels[topic], self._t, data))
        self._count(len(data))

    def _put_row(self, key: tuple[str, str, str], row: tuple[float, ...]) -> None:
        if self.closed:
            return
        rows = self._rows.get(key)
        if rows is None:
            rows = self._rows[key] = []
        rows.append(row)
        self._count()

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

    def flush(self) -> None:
        """Encode the buffered messages and hand them to the writer as one batch (the
        fixed-layout streams as blocks of payload rows, no bytes object per message)."""
        if not (self._pending or self._rows or self._scans or self._paths) or self._file is None:
            return
        with interrupt_deferred():
            pending, self._pending = self._pending, []
            rows, self._rows = self._rows, {}
            scans, self._scans = self._scans, {}
            paths, self._paths = self._paths, {}
            self._n_buffered = self._pending_bytes = 0
            epoch = np.uint64(self._epoch_ns)
            channels = np.array([c for c, _, _ in pending], dtype=np.int64)
            times = _log_times([t for _, t, _ in pending], epoch)
            blocks: list[tuple[int, np.ndarray, np.ndarray]] = []
            for key, values in rows.items():
                a = np.asarray(values, dtype=np.float64)
                sec, nanosec = _stamp_columns(a[:, 1])
                fields = np.column_stack((sec + self.epoch_s, nanosec, a[:, 2:]))
                t_ns = _log_times(a[:, 0], epoch)
                payload = self._encoder(key).encode_rows(fields)
                blocks.append((self._channels[key[0]], t_ns, payload))
                if key[0] == "/odom":  # map -> base_link: the pose columns of /odom
                    tf = self._encoder(("/tf", *key[1:])).encode_rows(fields[:, :6])
                    blocks.append((self._channels["/tf"], t_ns, tf))
            for (frame, n), batch in scans.items():
                a = np.asarray([row for row, _ in batch], dtype=np.float64)
                sec, nanosec = _stamp_columns(a[:, 1])
                fields = np.column_stack((sec + self.epoch_s, nanosec, a[:, 2:]))
                enc = self._encoder(("/scan", frame, "", str(n)))
                ranges = np.stack([r for _, r in batch])
                blocks.append((self._channels["/scan"], _log_times(a[:, 0], epoch),
                               enc.encode_rows(fields, [ranges])))
            blocks += [self._path_block(frame, n, batch) for (frame, n), batch in paths.items()]
            self._writer.write_blocks(channels, times, [p for _, _, p in pending], blocks)

    # ------------------------------------------------------------------ Recorder

    def begin(self, scene: StaticScene) -> None:
        self._lidar_x = scene.car.lidar_x
        self._lidar_z = scene.car.lidar_z
        if self._file is None:
            return
        with interrupt_deferred():
            meta = {"track_name": scene.track_name, **scene.metadata}
            meta.setdefault("recording_name", recording_name(scene))
            self._writer.add_metadata("sbamp_twin.scene", {k: str(v) for k, v in meta.items()})
            self._writer.add_metadata(
                "sbamp_twin.time",
                {
                    "epoch_unix_s": str(self.epoch_s),
                    "epoch_utc": SIM_EPOCH_UTC if self.epoch_s == SIM_EPOCH_S else "",
                    "meaning": "header stamps and log times = sim time + epoch_unix_s",
                },
            )
        laser = cv.FrameTransform(
            self.epoch_s + self._t,
            "base_link",
            "laser",
            Pose2D(self._lidar_x, 0.0, 0.0),
            self._lidar_z,
        )
        self._put("/tf_static", cv.tf_message_to_ros(self.types, [laser]))

    def set_time(self, t: float, step: int) -> None:
        # exactly these two assignments (PLAIN_SET_TIME): MultiRecorder may do them itself
        self._t = t
        self._step = step

    def log_truth(self, pose: Pose2D, speed: float, steering: float) -> None:
        """Ground truth has no topic on the car; /tf comes from odometry as it would there."""

    def log_odometry(self, odom: Odometry) -> None:
        # What odometry_to_ros and tf_message_to_ros([map -> base_link]) would give, as
        # rows for FixedLayoutCdr; the quaternion by the same math as yaw_to_quaternion.
        # One row for both: flush writes its /tf message from the /odom row's first
        # columns. Inlined (100 Hz): a tuple appended, a counter bumped.
        if self.closed:
            return
        p, tw = odom.pose, odom.twist
        h = 0.5 * p.theta
        key = ("/odom", odom.frame_id, odom.child_frame_id)
        rows = self._rows.get(key)
        if rows is None:
            rows = self._rows[key] = []
        rows.append((self._t, odom.stamp, p.x, p.y, math.sin(h), math.cos(h), tw.vx, tw.vy,
                     tw.omega))
        self._n_buffered += 2
        if self._n_buffered >= self.FLUSH_MESSAGES:
            self.flush()

    def log_scan(self, scan: Scan, laser_pose: Pose2D) -> None:
        # Buffered as a row and a copy of the ranges; flush encodes each batch of scans of
        # one layout at once (``encode_rows``), not one message per call.
        self._n_scans += 1
        if self.closed or (self._n_scans - 1) % self.every_n:
            return
        r = np.array(scan.ranges, dtype=np.float32).reshape(-1)  # a copy
        key = (scan.frame_id, r.size)
        scans = self._scans.get(key)
        if scans is None:
            scans = self._scans[key] = []
        scans.append(((self._t, scan.stamp, scan.angle_min, scan.angle_max,
                       scan.angle_increment, scan.time_increment, scan.scan_time,
                       scan.range_min, scan.range_max), r))
        self._count(r.nbytes)

    def log_grid(self, grid: OccupancyGrid) -> None:
        self._n_grids += 1
        if self.closed or (self._n_grids - 1) % self.every_n:
            return
        data = self._grid_cdr(grid)
        if self._t - self._last_grid_t < self._grid_period() - 1e-9:
            self._held_grid = (self._t, data)
            return
        self._last_grid_t, self._held_grid = self._t, None
        self._put_bytes("/occupancy_grid", data)

    def log_grid_from(self, make: GridSource) -> None:
        """The grid of this instant, built by ``make`` only when one is due (the last one
        offered is built at close, as the final map)."""
        self._n_grids += 1
        if self.closed or (self._n_grids - 1) % self.every_n:
            return
        if self._t - self._last_grid_t < self._grid_period() - 1e-9:
            self._held_source, self._held_grid = make, None
            return
        self._last_grid_t, self._held_grid, self._held_source = self._t, None, None
        self._put_bytes("/occupancy_grid", self._grid_cdr(make(self._t)))

    def _grid_period(self) -> float:
        if self.full_rate:
            return self.grid_period_s
        return grid_period(self.grid_period_s, self._grid_cells)

    def _grid_cdr(self, grid: OccupancyGrid) -> bytes:
        h, w = grid.data.shape
        self._grid_cells = h * w
        enc = self._encoder(("/occupancy_grid", grid.frame_id, "", str(h), str(w)))
        sec, nanosec = self._stamp(grid.stamp)
        _, _, qz, qw = cv.yaw_to_quaternion(grid.origin.theta)
        o = grid.origin
        values = (sec, nanosec, sec, nanosec, grid.resolution, o.x, o.y, qz, qw)
        return enc.encode_with_tail(values, grid.data)

    def log_waypoint(self, waypoint: Waypoint) -> None:
        row = (self._t, waypoint.stamp, waypoint.x, waypoint.y)
        self._put_row(("/next_waypoint", waypoint.frame_id, ""), row)

    def log_plan(self, result: PlanResult) -> None:
        # Buffered (a copy of the points) and encoded per batch, paths of one length at
        # once (flush); the quaternions by the same math as path_to_ros.
        path = result.path
        if path is None or self.closed:
            return
        pts = np.array(path.points, dtype=np.float64).reshape(-1, 2)
        key = (path.frame_id, len(pts))
        paths = self._paths.get(key)
        if paths is None:
            paths = self._paths[key] = []
        paths.append((self._t, path.stamp, pts))
        self._count(pts.nbytes)

    def _path_block(self, frame: str, n: int,
                    batch: list[tuple[float, float, np.ndarray]]) -> tuple[int, np.ndarray,
                                                                             np.ndarray]:
        """/rrt_path messages of ``n`` poses: what path_to_ros gives (each pose facing the
        next waypoint, yaw_to_quaternion's math per pose), as payload rows."""
        m = len(batch)
        pts = np.stack([q for _, _, q in batch]).reshape(m, n, 2)
        sec, nanosec = _stamp_columns(np.array([s for _, s, _ in batch], dtype=np.float64))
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
        times = _log_times([t for t, _, _ in batch], np.uint64(self._epoch_ns))
        return self._channels["/rrt_path"], times, enc.encode_rows(fields)

    def log_command(self, command: DriveCommand, state: ControllerState) -> None:
        if self.closed:
            return
        c = command
        rows = self._rows.get(_DRIVE_KEY)
        if rows is None:
            rows = self._rows[_DRIVE_KEY] = []
        rows.append((self._t, c.stamp, c.steering_angle, c.steering_angle_velocity, c.speed,
                     c.acceleration))
        self._n_buffered += 1
        if self._n_buffered >= self.FLUSH_MESSAGES:
            self.flush()

    def log_obstacles(self, obstacles: list[Obstacle]) -> None:
        """Run-time obstacles have no topic of the paper's nodes; the .rrd shows them."""

    def log_event(self, kind: str, text: str) -> None:
        self._put("/events", self.types.new(STRING, data=f"{kind}: {text}"))
        self._last_grid_t = -math.inf  # the next grid offered shows the aftermath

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
                if self._held_grid is not None:  # the final map, at its own time
                    t, data = self._held_grid
                    self._pending.append((self._channels["/occupancy_grid"], t, data))
                    self._held_grid = None
                if self._held_source is not None and self._file is not None:
                    data = self._grid_cdr(self._held_source(self._t))  # the map at the end
                    self._pending.append((self._channels["/occupancy_grid"], self._t, data))
                    self._held_source = None
                self.flush()
                if self._file is not None:
                    try:
                        self._writer.finish()
                    finally:
                        self._file.close()
                        self._file = None
            finally:
                self.closed = True


__all__ = ["SIM_EPOCH_S", "TOPICS", "McapRecorder"]
