"""``recording.rrd``: a run for the Rerun viewer, buffered and sent as columns.

Placement follows Rerun's documented conventions (see ``rerun_convert``): everything is in
the ``map`` frame, x right / y up; the layout is ``rerun_layout``, the look ``rerun_style``.

Cost: high-rate streams (truth, odometry, commands, DS field, scans, scalars) are buffered
as columns and sent with ``send_columns`` in batches (one Arrow conversion per batch, not
per sample); static things are logged once with ``static=True``; ``every_n`` thins scans,
grids and DS fields; an unchanged grid is not logged again, and grids are sent at most
once per ``grid_period_s`` of sim time (the last one at close). The trail is sent in
pieces of at most ``TRAIL_PIECE`` points, so its cost grows with the run, not its square.

Rates: by default the file holds what a person can see at replay speed, not every sample
(``VIEW_PERIODS``: scans at 5 Hz, trees at 2 Hz, the 100 Hz truth / odometry and 60 Hz
command series at <= 50 Hz, DS fields at 10 Hz), and every stream keeps its first sample
after an event (a disturbance or a collision is shown with the very next scan and tree);
``full_rate=True`` records every sample. Scans and trees are ~90% of the bytes and cannot
be made smaller without losing points (float32 positions of noisy hits do not compress;
an RRT* tree is rewired almost entirely between cycles, so deltas do not help).
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from pathlib import Path
from typing import ClassVar

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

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
from sbamp_twin.recording.base import StaticScene
from sbamp_twin.recording.factory import RRD_NAME, interrupt_deferred
from sbamp_twin.recording.rerun_convert import (
    equal_strips,
    grid_image_rows,
    obstacle_archetypes,
    quat_z,
    scaled_field,
    xyz,
)
from sbamp_twin.recording.rerun_layout import FOLLOW_BOX, FOLLOW_ENTITY, default_blueprint
from sbamp_twin.recording.rerun_style import (
    COLOR,
    FIELD_ARROW_OF_CAR_LENGTH,
    RADIUS,
    SERIES,
    Z_CENTERLINE,
    Z_DS,
    Z_GRID,
    Z_MARKER,
    Z_PATH,
    Z_POINTS,
    Z_TRAIL,
    Z_TREE,
)
from sbamp_twin.recording.run_name import recording_name

_NAN2 = (math.nan,) * 2
_NAN4 = (math.nan,) * 4


def _short_label(kind: str, text: str, t: float) -> str:
    """``teleport (translation 2.000) @ 8.00 s`` from the runner's text, for any kind: its
    first word and its parenthesised size, if any."""
    words = text.split()
    head = words[0] if words and kind == "disturbance" else kind
    size = re.search(r"\(([^()]*)\)", text)
    return f"{head}{f' ({size.group(1)})' if size else ''} @ {t:.2f} s"


class RerunRecorder:
    """Writes ``recording.rrd`` headless (``path`` may be the file or its directory)."""

    # Buffered rows (all entities) per batch: a 20 s run is one batch, so each entity costs
    # one send_columns call (~0.4 ms each, ~25 entities); the bytes of buffered grids,
    # scans and trees bound the memory held meanwhile.
    FLUSH_ROWS = 16384
    FLUSH_BYTES = 32 << 20
    TRAIL_EVERY = 10  # truth samples per trail point (10 Hz at 100 Hz truth)
    TRAIL_PIECE = 64  # points per trail entity (a full piece is never sent again)
    TRAIL_JUMP_M = 0.25  # a step this much longer than driving allows breaks the trail
    # Least sim time (s) between two recorded samples of a stream, unless ``full_rate``.
    VIEW_PERIODS: ClassVar[dict[str, float]] = {
        "scan": 0.2, "tree": 0.5, "truth": 0.02, "odom": 0.02, "cmd": 0.02, "field": 0.1
    }

    def __init__(
        self,
        path: Path,
        *,
        every_n: int = 1,
        grid_period_s: float = 1.0,
        application_id: str = "sbamp-twin",
        recording_name: str | None = None,
        full_rate: bool = False,
    ) -> None:
        """``every_n`` thins scans, grids and DS fields (1 = all); ``grid_period_s`` is the
        least sim time between two grids in the map view (a changed grid is held back
        until then, the last one is sent at close): a grid is ~100 kB and the planner
        updates it at 4 Hz, which made grids 2/3 of the recording's bytes and cost.
        Without ``recording_name`` the recording is named after the scene's scenario;
        ``full_rate`` records every sample instead of the viewer rates (``VIEW_PERIODS``)."""
        path = Path(path)
        if path.is_dir():
            path = path / RRD_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.every_n = max(1, int(every_n))
        self.full_rate = bool(full_rate)
        self.periods = {k: 0.0 if full_rate else p for k, p in self.VIEW_PERIODS.items()}
        self._kept = dict.fromkeys(self.periods, -math.inf)  # sim time of the last kept
        self.rec = rr.RecordingStream(application_id)
        self.rec.save(path)  # the blueprint (with the scene's camera) is sent by begin()
        self._recording_name = recording_name
        if recording_name:
            self.rec.send_recording_name(recording_name)
        self._scene: StaticScene | None = None
        self._start = (0.0, 0.0)
        self._t = 0.0
        self._step = 0
        # Row buffers, one tuple per sample, turned into columns at flush time.
        self._truth: list[tuple[float, ...]] = []  # t, step, x, y, theta, speed, steering
        self._odom: list[tuple[float, ...]] = []  # t, step, x, y, vx
        self._cmd: list[tuple[float, ...]] = []  # t, step, speed, steer, V, seg(4), attr(2)
        # t, step, laser x, y, theta, angle_min, angle_increment, range_min, range_max
        self._scan_rows: list[tuple[float, ...]] = []
        self._scan_ranges: list[np.ndarray] = []
        self._fields: list[tuple[float, int, np.ndarray, np.ndarray]] = []  # (K, 2) each
        self._scalar_names: dict[str, str] = {}
        self._scalars: dict[str, list[tuple[float, int, float]]] = defaultdict(list)
        self._grids: list[tuple[float, int, OccupancyGrid]] = []
        self._waypoints: list[tuple[float, ...]] = []  # t, step, x, y, ambiguous
        self._plans: list[tuple[float, int, np.ndarray, np.ndarray | None, np.ndarray]] = []
        # The true path driven so far, 1 in TRAIL_EVERY truth samples, in pieces [start,
        # end) of ``_trail`` (a continued piece repeats the previous piece's last point).
        self._trail: list[tuple[float, float, float]] = []
        self._pieces: list[list[int]] = []
        self._piece_sent: list[int] = []  # end index last sent, per piece
        self._trail_rows: list[tuple[float, int, int, int, int]] = []  # t, step, piece, s, e
        self._trail_styled = 0  # pieces whose static style is logged
        self._last_truth: tuple[float, float, float] | None = None  # t, x, y
        self._n_truth = 0
        self._n_events = 0
        self._bytes = 0
        self._rows = 0
        self._car_xy = np.zeros(2)
        self._last_pose: tuple[float, float, float] | None = None
        self._field_longest = FIELD_ARROW_OF_CAR_LENGTH * 0.58
        self._n_scans = self._n_grids = self._n_fields = 0
        self._last_grid: OccupancyGrid | None = None
        self._last_grid_t = -math.inf
        self._held_grid: tuple[float, int, OccupancyGrid] | None = None
        self.grid_period_s = float(grid_period_s)
        self.closed = False

    # ------------------------------------------------------------------ plumbing

    def _count(self) -> None:
        self._rows += 1
        if self._rows >= self.FLUSH_ROWS or self._bytes >= self.FLUSH_BYTES:
            self.flush()

    def _log(self, entity: str, *archetypes: object, static: bool = False) -> None:
        if self.closed:
            return
        with interrupt_deferred():
            self.rec.set_time("sim_time", duration=self._t)
            self.rec.set_time("step", sequence=self._step)
            self.rec.log(entity, *archetypes, static=static)

    def flush(self) -> None:
        """Send every buffered sample to the recording stream, as columns."""
        if self.closed or not self._rows:
            return
        with interrupt_deferred():
            truth, odom, cmd = self._truth, self._odom, self._cmd
            scans, ranges = self._scan_rows, self._scan_ranges
            fields, scalars = self._fields, self._scalars
            grids, waypoints, plans = self._grids, self._waypoints, self._plans
            trail_rows = self._trail_rows
            self._truth, self._odom, self._cmd, self._fields = [], [], [], []
            self._scan_rows, self._scan_ranges = [], []
            self._grids, self._waypoints, self._plans = [], [], []
            self._trail_rows = []
            self._scalars, self._rows, self._bytes = defaultdict(list), 0, 0
            if grids:
                self._send_grids(grids)
            if waypoints:
                a = np.asarray(waypoints, dtype=np.float64)
                positions = np.column_stack((a[:, 2], a[:, 3], np.full(len(a), Z_POINTS)))
                colors = np.where(
                    a[:, 4:5] > 0,
                    np.array([COLOR["waypoint_ambiguous"]]),
                    np.array([COLOR["waypoint"]]),
                ).astype(np.uint8)
                cols = rr.Points3D.columns(positions=positions, colors=colors)
                self._send_rows("map/waypoint", a, cols)
            if plans:
                self._send_plans(plans)
            if trail_rows:
                self._send_trail(trail_rows)
            if truth:
                a = np.asarray(truth, dtype=np.float64)
                n = len(a)
                half = 0.5 * a[:, 4]
                quat = np.column_stack((np.zeros(n), np.zeros(n), np.sin(half), np.cos(half)))
                pos = np.column_stack((a[:, 2], a[:, 3], np.zeros(n)))
                self._send_rows(
                    "map/car", a, rr.Transform3D.columns(translation=pos, quaternion=quat)
                )
                self._send_scalars("series/speed/actual", a, a[:, 5])
                self._send_scalars("series/steering/actual", a, a[:, 6])
            if odom:
                a = np.asarray(odom, dtype=np.float64)
                pos = np.column_stack((a[:, 2], a[:, 3], np.full(len(a), Z_POINTS)))
                self._send_rows("map/odom", a, rr.Points3D.columns(positions=pos))
                self._send_scalars("series/speed/odom", a, a[:, 4])
            if cmd:
                self._send_commands(np.asarray(cmd, dtype=np.float64))
            if scans:
                self._send_scans(np.asarray(scans, dtype=np.float64), ranges)
            if fields:
                idx = np.array([(t, st) for t, st, _, _ in fields], dtype=np.float64)
                origins = np.concatenate([o for _, _, o, _ in fields])
                vectors = np.concatenate([v for _, _, _, v in fields])
                cols = rr.Arrows3D.columns(
                    origins=xyz(origins, Z_DS), vectors=xyz(vectors, 0.0)
                ).partition([len(o) for _, _, o, _ in fields])
                self._send_rows("map/ds/field", idx, cols)
            for entity, rows in scalars.items():
                a = np.asarray(rows, dtype=np.float64)
                self._send_scalars(entity, a, a[:, 2])

    def _send_commands(self, a: np.ndarray) -> None:
        self._send_scalars("series/speed/cmd", a, a[:, 2])
        self._send_scalars("series/steering/cmd", a, a[:, 3])
        self._send_scalars("series/lyapunov/V", a, a[:, 4])
        seg = a[:, 5:9]
        ok = np.isfinite(seg).all(axis=1)
        if ok.any():
            z = np.full((int(ok.sum()), 2, 1), Z_DS)
            strips = np.concatenate((seg[ok].reshape(-1, 2, 2), z), axis=2)
            cols = rr.LineStrips3D.columns(strips=equal_strips(strips))
            self._send_rows("map/ds/segment", a[ok], cols)
        att = a[:, 9:11]
        ok = np.isfinite(att).all(axis=1)
        if ok.any():
            pos = np.column_stack((att[ok], np.full(int(ok.sum()), Z_POINTS)))
            self._send_rows("map/ds/attractor", a[ok], rr.Points3D.columns(positions=pos))

    def _send_scans(self, rows: np.ndarray, ranges: list[np.ndarray]) -> None:
        """All scans of a batch at once: the hits in ``map`` (what
        ``laser_pose.transform_points(scan.points())`` gives, in float32), as beam unit
        vectors rotated by each laser pose; no trigonometry per beam when the scans share
        their beam angles."""
        lengths = {len(r) for r in ranges}
        if len(lengths) == 1:
            r = np.stack(ranges)  # (S, B) float32
        else:  # beam counts differ: pad with NaN (not a hit)
            r = np.full((len(ranges), max(lengths)), np.nan, dtype=np.float32)
            for i, ri in enumerate(ranges):
                r[i, : len(ri)] = ri
        beam = np.arange(r.shape[1], dtype=np.float64)
        if (rows[:, 5] == rows[0, 5]).all() and (rows[:, 6] == rows[0, 6]).all():
            angle = rows[0, 5] + rows[0, 6] * beam  # (B,): one set of beams
        else:
            angle = rows[:, 5:6] + rows[:, 6:7] * beam  # (S, B)
        cb, sb = np.cos(angle), np.sin(angle)
        ct, st = np.cos(rows[:, 4:5]), np.sin(rows[:, 4:5])
        with np.errstate(invalid="ignore"):
            hit = np.isfinite(r) & (r >= rows[:, 7:8]) & (r <= rows[:, 8:9])
        pos = np.empty((int(hit.sum()), 3), dtype=np.float32)
        ux = (cb * ct - sb * st).astype(np.float32)
        pos[:, 0] = (rows[:, 2:3].astype(np.float32) + r * ux)[hit]
        uy = (sb * ct + cb * st).astype(np.float32)
        pos[:, 1] = (rows[:, 3:4].astype(np.float32) + r * uy)[hit]
        pos[:, 2] = Z_POINTS
        cols = rr.Points3D.columns(positions=pos).partition(hit.sum(axis=1).tolist())
        self._send_rows("map/scan", rows, cols)

    def _send_grids(self, grids: list[tuple[float, int, OccupancyGrid]]) -> None:
        idx = np.array([(t, st) for t, st, _ in grids], dtype=np.float64)
        data = [grid_image_rows(g).reshape(-1) for _, _, g in grids]
        if len({d.size for d in data}) == 1:
            data = np.stack(data)  # one contiguous copy: rerun's fast path for equal blobs
        fmt = [
            rr.components.ImageFormat(
                width=g.width, height=g.height, color_model="L", channel_datatype="U8"
            )
            for _, _, g in grids
        ]
        cols = rr.GridMap.columns(
            data=data,
            format=fmt,
            cell_size=[g.resolution for _, _, g in grids],
            translation=[[g.origin.x, g.origin.y, Z_GRID] for _, _, g in grids],
            quaternion=[quat_z(g.origin.theta) for _, _, g in grids],
        )
        self._send_rows("map/grid", idx, cols)

    def _send_plans(self, plans: list) -> None:
        idx = np.array([(t, st) for t, st, *_ in plans], dtype=np.float64)
        with_tree = [p[2] is not None for p in plans]
        if any(with_tree):
            trees = [p[2] for p in plans if p[2] is not None]
            cols = rr.LineStrips3D.columns(
                strips=equal_strips(np.concatenate(trees))
            ).partition([len(e) for e in trees])
            self._send_rows("map/plan/tree", idx[with_tree], cols)
        # a plan without a path clears the drawn path (an empty row)
        paths = [p[3] for p in plans]
        cols = rr.LineStrips3D.columns(strips=[q for q in paths if q is not None]).partition(
            [0 if q is None else 1 for q in paths]
        )
        self._send_rows("map/plan/path", idx, cols)
        goals = [p[4] for p in plans]
        cols = rr.Points3D.columns(positions=np.concatenate(goals)).partition(
            [len(g) for g in goals]
        )
        self._send_rows("map/plan/goal", idx, cols)

    def _send_trail(self, rows: list[tuple[float, int, int, int, int]]) -> None:
        trail = np.asarray(self._trail, dtype=np.float32).reshape(-1, 3)
        by_piece: dict[int, list[tuple[float, int, int, int, int]]] = defaultdict(list)
        for row in rows:
            by_piece[row[2]].append(row)
        for piece, prow in by_piece.items():
            if piece >= self._trail_styled:  # a new piece: its look, once
                self._trail_styled = piece + 1
                self.rec.log(
                    f"map/trail/{piece:04d}",
                    rr.LineStrips3D.from_fields(radii=RADIUS["trail"], colors=COLOR["trail"]),
                    static=True,
                )
            a = np.asarray(prow, dtype=np.float64)
            cols = rr.LineStrips3D.columns(strips=[trail[s:e] for _, _, _, s, e in prow])
            self._send_rows(f"map/trail/{piece:04d}", a, cols)

    def _send_rows(self, entity: str, rows: np.ndarray, columns: object) -> None:
        """``rows[:, 0]`` are sim times, ``rows[:, 1]`` steps."""
        idx = [
            rr.TimeColumn("sim_time", duration=rows[:, 0]),
            rr.TimeColumn("step", sequence=rows[:, 1].astype(np.int64)),
        ]
        self.rec.send_columns(entity, indexes=idx, columns=columns)

    def _send_scalars(self, entity: str, rows: np.ndarray, values: np.ndarray) -> None:
        ok = np.isfinite(values)  # NaN means "not defined here" (e.g. no reference)
        if ok.any():
            self._send_rows(entity, rows[ok], rr.Scalars.columns(scalars=values[ok]))

    def _scalar(self, entity: str, value: float) -> None:
        self._scalars[entity].append((self._t, self._step, value))
        self._rows += 1

    def _due(self, stream: str) -> bool:
        """Keep this sample of ``stream``? (at most one per ``periods[stream]`` of sim time)"""
        if self._t + 1e-9 < self._kept[stream] + self.periods[stream]:
            return False
        self._kept[stream] = self._t
        return True

    # ------------------------------------------------------------------ trail

    def _trail_point(self, x: float, y: float, speed: float) -> None:
        """One truth sample: extend the trail, or break it where the car jumped (a
        teleport is not a drive)."""
        t = self._t
        last, self._last_truth = self._last_truth, (t, x, y)
        jumped = False
        if last is not None:
            reach = 2.0 * max(abs(speed), 1.0) * (t - last[0])
            jumped = math.hypot(x - last[1], y - last[2]) > self.TRAIL_JUMP_M + reach
        keep = self._n_truth % self.TRAIL_EVERY == 0
        self._n_truth += 1
        if not (keep or jumped):
            return
        if jumped or not self._pieces:
            self._pieces.append([len(self._trail), len(self._trail)])
            self._piece_sent.append(0)
        elif self._pieces[-1][1] - self._pieces[-1][0] >= self.TRAIL_PIECE:
            end = self._pieces[-1][1]  # continue from the last point of the full piece
            self._pieces.append([end - 1, end])
            self._piece_sent.append(0)
        self._trail.append((x, y, Z_TRAIL))
        self._pieces[-1][1] = len(self._trail)

    def _queue_trail(self) -> None:
        """Queue a row for every piece grown since it was last sent (at plan rate)."""
        for i, (s, e) in enumerate(self._pieces):
            if e - s >= 2 and e != self._piece_sent[i]:
                self._trail_rows.append((self._t, self._step, i, s, e))
                self._piece_sent[i] = e
                self._rows += 1

    # ------------------------------------------------------------------ Recorder

    def begin(self, scene: StaticScene) -> None:
        self._scene = scene
        self._field_longest = FIELD_ARROW_OF_CAR_LENGTH * scene.car.length
        if len(scene.centerline):
            self._start = (float(scene.centerline[0][0]), float(scene.centerline[0][1]))
        if not self._recording_name:
            with interrupt_deferred():
                self.rec.send_recording_name(recording_name(scene))
        with interrupt_deferred():
            self.rec.send_blueprint(default_blueprint(scene, start=self._start))
        self._log("map", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        boxes, cyls = obstacle_archetypes(scene.walls, COLOR["wall"], 0.25)
        self._log("map/walls/boxes", boxes, static=True)
        self._log("map/walls/cylinders", cyls, static=True)
        line = np.asarray(scene.centerline, dtype=np.float64).reshape(-1, 2)
        if scene.centerline_closed and len(line) > 1:
            line = np.vstack((line, line[:1]))
        self._log(
            "map/centerline",
            rr.LineStrips3D(
                [xyz(line, Z_CENTERLINE)], radii=RADIUS["centerline"], colors=COLOR["centerline"]
            ),
            static=True,
        )
        car = scene.car
        cx = 0.5 * car.length - car.rear_overhang  # footprint centre ahead of base_link
        self._log(
            "map/car/footprint",
            rr.Boxes3D(
                centers=[[cx, 0.0, 0.05]],
                half_sizes=[[0.5 * car.length, car.half_width, 0.05]],
                colors=COLOR["car"],
                fill_mode="solid",
            ),
            rr.Arrows3D(
                origins=[[0, 0, 0.12]],
                vectors=[[car.length - car.rear_overhang, 0, 0]],
                colors=(255, 255, 255),
                radii=0.02,
            ),
            static=True,
        )
        # What the follow view tracks: Rerun frames a tracked entity by its bounding box, so
        # this invisible pair of points sets the view to the car and ~6 m of track ahead.
        self._log(
            FOLLOW_ENTITY.removeprefix("/"),
            rr.Points3D(FOLLOW_BOX, radii=1e-4, colors=(0, 0, 0, 0)),
            static=True,
        )
        self._log(
            "map/car/lidar",
            rr.Points3D([[car.lidar_x, 0.0, 0.13]], radii=0.05, colors=(20, 20, 24)),
            static=True,
        )
        for entity, (name, color, width) in SERIES.items():
            self._log(entity, rr.SeriesLines(colors=color, names=name, widths=width), static=True)
        # Styles of the columnar entities, once: static components join every row.
        points = rr.Points3D.from_fields
        lines = rr.LineStrips3D.from_fields
        for entity, arch in (
            ("map/scan", points(radii=RADIUS["scan"], colors=COLOR["scan"])),
            ("map/odom", points(radii=RADIUS["odom"], colors=COLOR["odom"])),
            ("map/ds/attractor", points(radii=RADIUS["attractor"], colors=COLOR["attractor"])),
            ("map/ds/segment", lines(radii=RADIUS["segment"], colors=COLOR["segment"])),
            (
                "map/ds/field",
                rr.Arrows3D.from_fields(radii=RADIUS["field"], colors=COLOR["field"]),
            ),
            ("map/plan/tree", lines(radii=RADIUS["tree"], colors=COLOR["tree"])),
            ("map/plan/path", lines(radii=RADIUS["path"], colors=COLOR["path"])),
            ("map/plan/goal", points(radii=RADIUS["goal"], colors=COLOR["path"])),
            ("map/waypoint", points(radii=RADIUS["waypoint"])),
            (
                "map/grid",
                rr.GridMap.from_fields(colormap=rr.components.Colormap.RvizMap, opacity=0.8),
            ),
        ):
            self._log(entity, arch, static=True)

    def set_time(self, t: float, step: int) -> None:
        self._t = float(t)
        self._step = int(step)

    def log_truth(self, pose: Pose2D, speed: float, steering: float) -> None:
        self._car_xy = pose.xy
        self._last_pose = (pose.x, pose.y, pose.theta)
        self._trail_point(pose.x, pose.y, speed)
        if not self._due("truth"):
            return
        self._truth.append((self._t, self._step, pose.x, pose.y, pose.theta, speed, steering))
        self._count()

    def log_odometry(self, odom: Odometry) -> None:
        if not self._due("odom"):
            return
        self._odom.append((self._t, self._step, odom.pose.x, odom.pose.y, odom.twist.vx))
        self._count()

    def log_scan(self, scan: Scan, laser_pose: Pose2D) -> None:
        self._n_scans += 1
        if (self._n_scans - 1) % self.every_n or not self._due("scan"):
            return
        lp = laser_pose
        self._scan_rows.append(
            (
                self._t,
                self._step,
                lp.x,
                lp.y,
                lp.theta,
                scan.angle_min,
                scan.angle_increment,
                scan.range_min,
                scan.range_max,
            )
        )
        ranges = np.array(scan.ranges, dtype=np.float32)  # a copy
        self._scan_ranges.append(ranges)
        self._bytes += 3 * ranges.nbytes  # ~ the hits it becomes
        self._count()

    def log_grid(self, grid: OccupancyGrid) -> None:
        self._n_grids += 1
        if (self._n_grids - 1) % self.every_n:
            return
        last = self._last_grid
        if (
            last is not None
            and last.data.shape == grid.data.shape
            and last.origin == grid.origin
            and np.array_equal(last.data, grid.data)
        ):
            self._held_grid = None  # the viewer keeps showing the last one, still current
            return
        if self._t - self._last_grid_t < self.grid_period_s:
            self._held_grid = (self._t, self._step, grid)  # sent at close if still the latest
            return
        self._add_grid(self._t, self._step, grid)

    def _add_grid(self, t: float, step: int, grid: OccupancyGrid) -> None:
        self._last_grid, self._last_grid_t, self._held_grid = grid, t, None
        self._grids.append((t, step, grid))
        self._bytes += grid.data.nbytes
        self._count()

    def log_waypoint(self, waypoint: Waypoint) -> None:
        self._waypoints.append(
            (self._t, self._step, waypoint.x, waypoint.y, float(waypoint.ambiguous))
        )
        self._count()

    def log_plan(self, result: PlanResult) -> None:
        strips = None  # the tree at the viewer rate; path and goal of every plan
        if self._due("tree"):
            edges = np.asarray(result.tree_edges, dtype=np.float32).reshape(-1, 2, 2)
            z = np.full((len(edges), 2, 1), Z_TREE, np.float32)
            strips = np.concatenate((edges, z), 2)
            self._bytes += strips.nbytes
        path = None
        if result.path is not None and len(result.path) > 0:
            path = xyz(result.path.points, Z_PATH)
        goal = xyz(result.goal, Z_POINTS).reshape(-1, 3)[:1]
        self._plans.append((self._t, self._step, strips, path, goal))
        self._queue_trail()
        self._count()
        for key, value in (
            ("latency_ms", 1e3 * result.compute_time_s),
            ("iterations", result.iterations),
            ("tree_size", result.tree_size),
            ("solved", float(result.solved)),
            ("cost", result.cost),
        ):
            self._scalar(f"series/planner/{key}", float(value))
        self._count()

    def log_command(self, command: DriveCommand, state: ControllerState) -> None:
        seg = _NAN4 if state.segment is None else tuple(np.ravel(state.segment).tolist())
        att = _NAN2 if state.attractor is None else tuple(np.ravel(state.attractor).tolist())
        if self._due("cmd"):
            self._cmd.append(
                (self._t, self._step, command.speed, command.steering_angle, state.lyapunov,
                 *seg, *att)
            )
        self._n_fields += 1
        if (
            len(state.field_points)
            and (self._n_fields - 1) % self.every_n == 0
            and self._due("field")
        ):
            points = np.array(state.field_points, dtype=np.float64).reshape(-1, 2)  # copies
            vectors = scaled_field(state.field_vectors, self._field_longest)
            self._fields.append((self._t, self._step, points, vectors))
            self._rows += 1
        self._count()

    def log_obstacles(self, obstacles: list[Obstacle]) -> None:
        boxes, cyls = obstacle_archetypes(obstacles, COLOR["obstacle"], 0.3)
        self._log("map/obstacles/boxes", boxes)
        self._log("map/obstacles/cylinders", cyls)

    def log_event(self, kind: str, text: str) -> None:
        """One marker per event, kept for the rest of the run (collisions red, every other
        kind purple), on the ground under the car, labelled with the kind, the size and
        the time; the events table has the runner's whole text."""
        color = COLOR["collision"] if kind == "collision" else COLOR["disturbance"]
        self._kept = dict.fromkeys(self._kept, -math.inf)  # show the aftermath at once
        self._log("events", rr.TextLog(f"[{kind}] {text}", level="WARN", color=color))
        self._log(
            f"map/events/{self._n_events:03d}",
            rr.Points3D(
                [[self._car_xy[0], self._car_xy[1], Z_MARKER]],
                radii=RADIUS["marker"],
                colors=color,
                labels=_short_label(kind, text, self._t),
                show_labels=True,
            ),
        )
        self._n_events += 1

    def log_scalars(self, values: dict[str, float]) -> None:
        names = self._scalar_names
        for key, value in values.items():
            entity = names.get(key)
            if entity is None:
                parts = (rr.escape_entity_path_part(p) for p in str(key).split("/") if p)
                entity = names[key] = "series/scalars/" + "/".join(parts)
            self._scalar(entity, float(value))
        self._count()

    @property
    def car_pose(self) -> tuple[float, float, float] | None:
        """The last true pose logged (x, y, theta), if any."""
        return self._last_pose

    def final_blueprint(self) -> rrb.Blueprint | None:
        """A layout to send at close in place of ``begin``'s (None: keep that one); e.g. the
        screenshot script frames the car's last pose with it."""
        return None

    def close(self) -> None:
        """Send what is buffered (and ``final_blueprint``, if any), then flush and finish
        the file (footer included).

        Idempotent; a Ctrl-C arriving meanwhile is delivered after the file is complete.
        """
        if self.closed:
            return
        with interrupt_deferred():
            try:
                if self._held_grid is not None:  # the final map, not one up to a period old
                    self._add_grid(*self._held_grid)
                self._queue_trail()
                self.flush()
                final = self.final_blueprint()
                if final is not None:
                    self.rec.send_blueprint(final)
                self.rec.flush()
                self.rec.disconnect()  # drops the file sink: writes the footer
            finally:
                self.closed = True


__all__ = ["RerunRecorder"]
