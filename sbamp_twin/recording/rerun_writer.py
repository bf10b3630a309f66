"""The writing side of ``recording.rrd``: a ``RerunBatch`` of buffered rows to Rerun columns.

``RerunRecorder`` fills a batch in the run's thread; ``RerunWriter.write`` turns it into
``send_columns`` calls (``rerun_send``) on its own recording stream, in the run's thread or
in the writer process (``writer_host``): the same code either way, so the file is too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from sbamp_twin.messages import Obstacle, OccupancyGrid
from sbamp_twin.recording.base import StaticScene
from sbamp_twin.recording.rerun_convert import obstacle_archetypes, scaled_fields, xyz
from sbamp_twin.recording.rerun_layout import default_blueprint
from sbamp_twin.recording.rerun_scene import log_scene
from sbamp_twin.recording.rerun_send import (
    EventRow,
    partitioned,
    send_commands,
    send_events,
    send_grids,
    send_plans,
    send_rows,
    send_scalars,
    send_scans,
    time_columns,
)
from sbamp_twin.recording.rerun_style import COLOR, Z_DS, Z_POINTS
from sbamp_twin.recording.rerun_trail import TrailRow, TrailSender
from sbamp_twin.recording.run_name import recording_name


@dataclass
class RerunBatch:
    """What ``RerunRecorder`` buffered since its last flush. The ``bytes`` fields are rows
    of float64 (their widths in ``WIDTHS``); times and steps lead every row."""

    truth: bytes = b""  # t, step, x, y, theta, speed, steering
    odom: bytes = b""  # t, step, x, y, vx
    cmd: bytes = b""  # t, step, speed, steer, V, DS segment (4), attractor (2)
    # t, step, laser x, y, theta, angle_min, angle_increment, range_min, range_max
    scans: bytes = b""
    # (S, B) float32, one row per scan row (a list of arrays if beam counts differ)
    ranges: np.ndarray | list[np.ndarray] = field(default_factory=list)
    waypoints: bytes = b""  # t, step, x, y, ambiguous
    scalars: dict[str, bytes] = field(default_factory=dict)  # entity -> rows of t, step, value
    field_rows: bytes = b""  # t, step, points in the field
    field_points: np.ndarray | None = None  # (K, 2) of every field, stacked
    field_vectors: np.ndarray | None = None  # the same for the vectors
    grids: list[tuple[float, int, OccupancyGrid]] = field(default_factory=list)
    events: list[EventRow] = field(default_factory=list)
    plans: bytes = b""  # t, step, has a tree, path length (-1: none), goal x, y (NaN: none)
    plan_paths: bytes = b""  # x, y of every path's points, in order
    plan_trees: np.ndarray | None = None  # (E, 2, 3) float32: the strips of every tree
    plan_tree_sizes: np.ndarray | None = None  # edges per tree
    trail_rows: list[TrailRow] = field(default_factory=list)
    trail_points: bytes = b""  # the trail points added since the last batch (x, y, z)


WIDTHS = {"truth": 7, "odom": 5, "cmd": 11, "scans": 9, "waypoints": 5, "scalars": 3,
          "fields": 3, "plans": 6}


def _rows(data: bytes, width: int) -> np.ndarray:
    return np.frombuffer(data, dtype=np.float64).reshape(-1, width)


class RerunWriter:
    """Writes ``path`` (a ``.rrd`` file) from the batches it is given."""

    def __init__(self, path: str | Path, application_id: str = "sbamp-twin",
                 recording_name: str | None = None) -> None:
        self.rec = rr.RecordingStream(application_id)
        self.rec.save(Path(path))  # the blueprint (with the scene's camera) is sent by begin
        self._recording_name = recording_name
        if recording_name:
            self.rec.send_recording_name(recording_name)
        self.trail = TrailSender()
        self._field_longest = 0.0
        self._final_blueprint: rrb.Blueprint | None = None

    def begin(self, scene: StaticScene, start: tuple[float, float],
              field_longest: float) -> None:
        """The recording's name, its layout and the static scene."""
        self._field_longest = field_longest
        if not self._recording_name:
            self.rec.send_recording_name(recording_name(scene))
        self.rec.send_blueprint(default_blueprint(scene, start=start))
        log_scene(self.rec, scene)

    def obstacles(self, t: float, step: int, obstacles: list[Obstacle]) -> None:
        """The run-time obstacles as they are from ``t`` on."""
        boxes, cylinders = obstacle_archetypes(obstacles, COLOR["obstacle"], 0.3)
        self.rec.set_time("sim_time", duration=float(t))
        self.rec.set_time("step", sequence=int(step))
        self.rec.log("map/obstacles/boxes", boxes)
        self.rec.log("map/obstacles/cylinders", cylinders)

    def final_blueprint(self, blueprint: rrb.Blueprint) -> None:
        """A layout to send at close in place of ``begin``'s."""
        self._final_blueprint = blueprint

    def write(self, b: RerunBatch) -> None:
        """Send a batch to the recording stream, as columns."""
        rec = self.rec
        if b.events:
            send_events(rec, b.events)
        if b.grids:
            send_grids(rec, b.grids)
        if b.waypoints:
            a = _rows(b.waypoints, WIDTHS["waypoints"])
            positions = np.column_stack((a[:, 2], a[:, 3], np.full(len(a), Z_POINTS)))
            colors = np.where(
                a[:, 4:5] > 0,
                np.array([COLOR["waypoint_ambiguous"]]),
                np.array([COLOR["waypoint"]]),
            ).astype(np.uint8)
            cols = rr.Points3D.columns(positions=positions, colors=colors)
            send_rows(rec, "map/waypoint", a, cols)
        if b.plans:
            send_plans(rec, _rows(b.plans, WIDTHS["plans"]), _rows(b.plan_paths, 2),
                       b.plan_trees if b.plan_trees is not None else np.zeros((0, 2, 3)),
                       b.plan_tree_sizes if b.plan_tree_sizes is not None else np.zeros(0))
        self.trail.send(rec, b.trail_rows, b.trail_points)
        if b.truth:
            a = _rows(b.truth, WIDTHS["truth"])
            n = len(a)
            half = 0.5 * a[:, 4]
            quat = np.column_stack((np.zeros(n), np.zeros(n), np.sin(half), np.cos(half)))
            pos = np.column_stack((a[:, 2], a[:, 3], np.zeros(n)))
            times = time_columns(a)
            send_rows(rec, "map/car", a,
                      rr.Transform3D.columns(translation=pos, quaternion=quat), times)
            send_scalars(rec, "series/speed/actual", a, a[:, 5], times)
            send_scalars(rec, "series/steering/actual", a, a[:, 6], times)
        if b.odom:
            a = _rows(b.odom, WIDTHS["odom"])
            pos = np.column_stack((a[:, 2], a[:, 3], np.full(len(a), Z_POINTS)))
            times = time_columns(a)
            send_rows(rec, "map/odom", a, rr.Points3D.columns(positions=pos), times)
            send_scalars(rec, "series/speed/odom", a, a[:, 4], times)
        if b.cmd:
            send_commands(rec, _rows(b.cmd, WIDTHS["cmd"]))
        if b.scans:
            send_scans(rec, _rows(b.scans, WIDTHS["scans"]), b.ranges)
        if b.field_rows and b.field_points is not None and b.field_vectors is not None:
            idx = _rows(b.field_rows, WIDTHS["fields"])
            sizes = idx[:, 2].astype(np.int64)
            vectors = scaled_fields(b.field_vectors, sizes, self._field_longest)
            arrows = partitioned(
                rr.Arrows3D.from_fields(origins=xyz(b.field_points, Z_DS),
                                        vectors=xyz(vectors, 0.0)), sizes)
            send_rows(rec, "map/ds/field", idx, arrows)
        for entity, rows in b.scalars.items():
            a = _rows(rows, WIDTHS["scalars"])
            send_scalars(rec, entity, a, a[:, 2])

    def close(self) -> None:
        """The final layout, if any; then the file is finished (footer included)."""
        if self._final_blueprint is not None:
            self.rec.send_blueprint(self._final_blueprint)
        self.rec.flush()
        self.rec.disconnect()  # drops the file sink: writes the footer


__all__ = ["WIDTHS", "RerunBatch", "RerunWriter"]
