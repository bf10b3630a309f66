"""``run.mcap``: a run as ROS 2 topics (ros2msg schemas, CDR), for Foxglove and ROS 2 tools.

``McapRecorder`` buffers what the runtime logs (the high-rate streams /odom, /tf, /drive,
/next_waypoint and /scan as packed rows of numbers and ranges) and hands it per batch to
its writer (``mcap_encode.McapWriter``: CDR payload rows from ``ros.convert``'s message
layouts, then ``McapBatchWriter``: one plain MCAP file, zstd chunks, full summary and
indexes), in this thread or in the writer process (``writer_host``). A test checks every
recorded message against rosbags' serializer of ``convert``'s message.
Log time = publish time = the sim time of ``set_time``; header stamps are the messages'
own stamps; both are shifted by a fixed epoch (``SIM_EPOCH_S``, 2000-01-01T00:00:00Z, stated
in the file's ``sbamp_twin.time`` metadata), so Foxglove and Rerun show a date users
recognise and a clock that reads sim time, and the stamps stay deterministic. Frames:
``map`` -> ``base_link`` -> ``laser``. Chunks are zstd-compressed (occupancy grids shrink
3x more than with LZ4; Foxglove, rosbags and the mcap library all read zstd).

Batches are handed over under ``interrupt_deferred``, so a Ctrl-C can never land in the
middle of a record.
"""

from __future__ import annotations

import math
import os
import struct
from pathlib import Path

import numpy as np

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
    Waypoint,
)
from sbamp_twin.params import F1TENTH
from sbamp_twin.recording.base import MCAP_NAME, GridSource, StaticScene, grid_period
from sbamp_twin.recording.mcap_encode import SIM_EPOCH_S, TOPICS, McapBatch
from sbamp_twin.recording.mcap_writer import checked_compression
from sbamp_twin.recording.run_name import recording_name
from sbamp_twin.recording.writer_host import make_link

# Rows of 2, 4, 6 and 9 float64 as bytes (a row packed while its values are hot in the cache;
# the writer reads a batch's rows as one array).
_PACK = {n: struct.Struct(f"={n}d").pack for n in (2, 4, 6, 9)}
_DRIVE_KEY = ("/drive", "base_link", "")


class McapRecorder:
    """Writes ``run.mcap`` (``path`` may be the file or its directory)."""

    # Buffered messages (all topics) per batch, ~7 s of sim time: bigger batches cost no
    # less per message, and they leave the writer thread's compression to the close,
    # which a run then waits for (the writer cuts chunks at chunk_size either way).
    FLUSH_MESSAGES = 2048
    PROCESS_FLUSH_MESSAGES = 1024  # the same, when the writer process encodes (~3.5 s)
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
        writer: str = "inline",
    ) -> None:
        """``epoch_s`` (whole Unix seconds) is added to every stamp and log time (0: raw sim
        time); ``compression`` is the chunks' ("zstd", "lz4" or ""). Every message is
        recorded (a replay needs every scan and odometry) except occupancy grids: unless
        ``full_rate``, a changed grid waits until ``grid_period_s`` of sim time has passed
        since the last one (the latest waiting grid is written then, or at close), as
        map servers publish maps; the planner's 4 Hz grids were 2/3 of the file. Maps of
        more than ``base.GRID_CELLS_PER_S`` cells wait longer (``base.grid_period``), the
        first grid after an event does not wait, and grids offered with ``log_grid_from``
        are built only when written. ``writer`` is where the file is encoded and written:
        "inline" (in the calling thread) or "process" (the writer process, ``writer_host``)."""
        checked_compression(compression)  # here: the writer process would say it late
        path = Path(path)
        if path.is_dir():
            path = path / MCAP_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.every_n = max(1, int(every_n))
        self.epoch_s = int(epoch_s)
        if writer == "process":
            # a batch costs the run only its pickling: smaller ones keep the writer busy
            # during the run, so the close waits for a small last batch only
            self.FLUSH_MESSAGES = self.PROCESS_FLUSH_MESSAGES
        self._link = make_link(writer, path.name, "mcap", {
            "path": os.path.abspath(path),  # (the writer process has a cwd of its own)
            "chunk_size": chunk_size, "epoch_s": self.epoch_s,
            "compression": compression})
        self._new_batch()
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
        self._held_grid: tuple[float, OccupancyGrid] | None = None  # (log time, grid)
        self._held_source: GridSource | None = None  # newest grid offered, not yet built
        self.closed = False

    # ------------------------------------------------------------------ plumbing

    def _new_batch(self) -> None:
        # Events and grids (log time s, message); rows of the fixed-layout streams per
        # (topic, frame ids), each packed: (log time s, stamp s, field values...).
        self._messages: list[tuple[str, float, str | OccupancyGrid]] = []
        self._rows: dict[tuple[str, str, str], list[bytes]] = {}
        # paths per (frame id, length): packed (log time, stamp) rows, and their points
        self._paths: dict[tuple[str, int], tuple[list[bytes], list[bytes]]] = {}
        # scans per (frame id, beam count): packed rows of log time, stamp, fields...; ranges
        self._scans: dict[tuple[str, int], tuple[list[bytes], list[np.ndarray]]] = {}
        self._n_buffered = 0
        self._pending_bytes = 0

    def _count(self, nbytes: int = 0) -> None:
        self._n_buffered += 1
        self._pending_bytes += nbytes
        if self._n_buffered >= self.FLUSH_MESSAGES or self._pending_bytes >= self.FLUSH_BYTES:
            self.flush()

    def _put(self, topic: str, t: float, msg: str | OccupancyGrid, nbytes: int = 0) -> None:
        self._messages.append((topic, t, msg))
        self._count(nbytes)

    def _put_row(self, key: tuple[str, str, str], row: bytes) -> None:
        if self.closed:
            return
        rows = self._rows.get(key)
        if rows is None:
            rows = self._rows[key] = []
        rows.append(row)
        self._count()

    def flush(self) -> None:
        """Hand the buffered messages to the writer as one batch."""
        if self.closed or not (self._messages or self._rows or self._scans or self._paths):
            return
        # few objects: rows joined into bytes, ranges stacked (a pickle per array costs)
        join = b"".join
        batch = McapBatch(
            messages=self._messages,
            rows={key: join(rows) for key, rows in self._rows.items()},
            scans={key: (join(rows), np.stack(ranges))
                   for key, (rows, ranges) in self._scans.items()},
            paths={key: (join(rows), join(points))
                   for key, (rows, points) in self._paths.items()},
        )
        self._new_batch()
        with interrupt_deferred():
            self._link.call("write", batch)

    # ------------------------------------------------------------------ Recorder

    def begin(self, scene: StaticScene) -> None:
        self._lidar_x = scene.car.lidar_x
        self._lidar_z = scene.car.lidar_z
        if self.closed:
            return
        meta = {"track_name": scene.track_name, **scene.metadata}
        meta.setdefault("recording_name", recording_name(scene))
        with interrupt_deferred():
            self._link.call("begin", {k: str(v) for k, v in meta.items()}, self._t,
                            self._lidar_x, self._lidar_z)

    def set_time(self, t: float, step: int) -> None:
        # exactly these two assignments (PLAIN_SET_TIME): MultiRecorder may do them itself
        self._t = t
        self._step = step

    def log_truth(self, pose: Pose2D, speed: float, steering: float) -> None:
        """Ground truth has no topic on the car; /tf comes from odometry as it would there."""

    def log_odometry(self, odom: Odometry) -> None:
        # What odometry_to_ros and tf_message_to_ros([map -> base_link]) would give, as
        # rows for FixedLayoutCdr; the quaternion by the same math as yaw_to_quaternion.
        # One row for both: the writer makes its /tf message from the /odom row's first
        # columns. Inlined (100 Hz): a row packed, a counter bumped.
        if self.closed:
            return
        p, tw = odom.pose, odom.twist
        h = 0.5 * p.theta
        key = ("/odom", odom.frame_id, odom.child_frame_id)
        rows = self._rows.get(key)
        if rows is None:
            rows = self._rows[key] = []
        rows.append(_PACK[9](self._t, odom.stamp, p.x, p.y, math.sin(h), math.cos(h),
                             tw.vx, tw.vy, tw.omega))
        self._n_buffered += 2
        if self._n_buffered >= self.FLUSH_MESSAGES:
            self.flush()

    def log_scan(self, scan: Scan, laser_pose: Pose2D) -> None:
        # Buffered as a row and a copy of the ranges; the writer encodes each batch of
        # scans of one layout at once (``encode_rows``), not one message per call.
        self._n_scans += 1
        if self.closed or (self._n_scans - 1) % self.every_n:
            return
        r = np.array(scan.ranges, dtype=np.float32).reshape(-1)  # a copy
        key = (scan.frame_id, r.size)
        scans = self._scans.get(key)
        if scans is None:
            scans = self._scans[key] = ([], [])
        scans[0].append(_PACK[9](self._t, scan.stamp, scan.angle_min, scan.angle_max,
                                 scan.angle_increment, scan.time_increment, scan.scan_time,
                                 scan.range_min, scan.range_max))
        scans[1].append(r)
        self._count(r.nbytes)

    def log_grid(self, grid: OccupancyGrid) -> None:
        self._n_grids += 1
        if self.closed or (self._n_grids - 1) % self.every_n:
            return
        self._grid_cells = grid.data.size
        if self._t - self._last_grid_t < self._grid_period() - 1e-9:
            self._held_grid = (self._t, grid)
            return
        self._last_grid_t, self._held_grid = self._t, None
        self._put("/occupancy_grid", self._t, grid, grid.data.nbytes)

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
        grid = make(self._t)
        self._grid_cells = grid.data.size
        self._put("/occupancy_grid", self._t, grid, grid.data.nbytes)

    def _grid_period(self) -> float:
        if self.full_rate:
            return self.grid_period_s
        return grid_period(self.grid_period_s, self._grid_cells)

    def log_waypoint(self, waypoint: Waypoint) -> None:
        row = _PACK[4](self._t, waypoint.stamp, waypoint.x, waypoint.y)
        self._put_row(("/next_waypoint", waypoint.frame_id, ""), row)

    def log_plan(self, result: PlanResult) -> None:
        # Buffered (a copy of the points); the writer encodes paths of one length at once.
        path = result.path
        if path is None or self.closed:
            return
        pts = np.asarray(path.points, dtype=np.float64).reshape(-1, 2)
        key = (path.frame_id, len(pts))
        paths = self._paths.get(key)
        if paths is None:
            paths = self._paths[key] = ([], [])
        paths[0].append(_PACK[2](self._t, path.stamp))
        paths[1].append(pts.tobytes())
        self._count(pts.nbytes)

    def log_command(self, command: DriveCommand, state: ControllerState) -> None:
        if self.closed:
            return
        c = command
        rows = self._rows.get(_DRIVE_KEY)
        if rows is None:
            rows = self._rows[_DRIVE_KEY] = []
        rows.append(_PACK[6](self._t, c.stamp, c.steering_angle, c.steering_angle_velocity,
                             c.speed, c.acceleration))
        self._n_buffered += 1
        if self._n_buffered >= self.FLUSH_MESSAGES:
            self.flush()

    def log_obstacles(self, obstacles: list[Obstacle]) -> None:
        """Run-time obstacles have no topic of the paper's nodes; the .rrd shows them."""

    def log_event(self, kind: str, text: str) -> None:
        if not self.closed:
            self._put("/events", self._t, f"{kind}: {text}")
        self._last_grid_t = -math.inf  # the next grid offered shows the aftermath

    def log_scalars(self, values: dict[str, float]) -> None:
        """Scalars go to the .rrd and metrics.json, not to ROS topics."""

    def finish(self) -> None:
        """Hand over what is buffered and ask the writer to write the summary and footer;
        ``close`` waits until it has. Later calls record nothing."""
        if self.closed:
            return
        with interrupt_deferred():
            try:
                if self._held_grid is not None:  # the final map, at its own time
                    t, grid = self._held_grid
                    self._messages.append(("/occupancy_grid", t, grid))
                    self._held_grid = None
                if self._held_source is not None:  # the map as it is at the end
                    self._messages.append(
                        ("/occupancy_grid", self._t, self._held_source(self._t)))
                    self._held_source = None
                self.flush()
            finally:
                self.closed = True
                self._link.finish()

    def close(self) -> None:
        """``finish``, then wait until the file is complete. Safe to call twice or during
        Ctrl-C (one deferred block: a Ctrl-C is delivered after the footer is written)."""
        with interrupt_deferred():
            try:
                self.finish()
            finally:
                self._link.close()


__all__ = ["SIM_EPOCH_S", "TOPICS", "McapRecorder"]
