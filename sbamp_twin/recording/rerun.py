"""``recording.rrd``: a run for the Rerun viewer, with its layout (blueprint) in the file.

The map is a top-down ``Spatial3DView`` of z = 0 primitives rather than a ``Spatial2DView``:
Rerun's 2-D views are image-like (y down) and ignore ViewCoordinates (rerun issue #1387),
which would mirror every track; the 3-D view keeps REP 103's x right / y up, and
``rr.GridMap`` places the occupancy grid in map coordinates (lower-left corner = origin,
row 0 at the bottom, ROS colour map).

Cost: high-rate streams (truth, odometry, commands, DS field, scans, scalars) are buffered
as columns and sent with ``send_columns`` in batches (one Arrow conversion per batch, not
per sample); static things are logged once with ``static=True``; ``every_n`` thins scans,
grids and DS fields; an unchanged grid is not logged again, and grids are sent at most
once per ``grid_period_s`` of sim time (the last one at close).
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from sbamp_twin.errors import UserInputError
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

_Z_GRID, _Z_LINES, _Z_TOP = -0.02, 0.01, 0.03  # keep overlays above the grid texture

_NAN2 = (math.nan,) * 2
_NAN4 = (math.nan,) * 4

_COLOR = {
    "wall": (120, 120, 130),
    "centerline": (90, 160, 255),
    "car": (230, 60, 60),
    "scan": (255, 200, 40),
    "tree": (150, 150, 150),
    "path": (40, 220, 90),
    "segment": (255, 120, 0),
    "attractor": (255, 0, 200),
    "waypoint": (0, 200, 255),
    "field": (180, 90, 255),
    "odom": (255, 255, 255),
    "obstacle": (200, 80, 40),
    "event": (255, 40, 40),
}


def _xyz(xy: np.ndarray, z: float) -> np.ndarray:
    xy = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
    return np.column_stack((xy, np.full(len(xy), z, dtype=np.float32)))


def _equal_strips(strips: np.ndarray) -> pa.Array:
    """(S, K, 3) strips of K points each as an Arrow LineStrip3D array, built in one go
    (rerun's own converter walks the strips in Python: ~1 us per strip)."""
    s, k = strips.shape[:2]
    dtype = rr.components.LineStrip3DBatch._ARROW_DATATYPE
    inner = rr.components.Position3DBatch(strips.reshape(-1, 3)).as_arrow_array()
    offsets = pa.array(np.arange(0, s * k + 1, k, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, inner, type=dtype)


def _quat_z(theta: float) -> list[float]:
    return [0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta)]


def _obstacle_archetypes(
    obstacles: list[Obstacle], color: tuple[int, int, int], height: float
) -> tuple[rr.Boxes3D, rr.Cylinders3D]:
    boxes = [o for o in obstacles if o.shape != "cylinder"]
    cyls = [o for o in obstacles if o.shape == "cylinder"]
    return (
        rr.Boxes3D(
            centers=[[o.pose.x, o.pose.y, 0.5 * height] for o in boxes],
            half_sizes=[[o.half_extents[0], o.half_extents[1], 0.5 * height] for o in boxes],
            quaternions=[_quat_z(o.pose.theta) for o in boxes],
            colors=color,
            fill_mode="solid",
        ),
        rr.Cylinders3D(
            centers=[[o.pose.x, o.pose.y, 0.5 * height] for o in cyls],
            radii=[o.half_extents[0] for o in cyls],
            lengths=[height] * len(cyls),
            colors=color,
            fill_mode="solid",
        ),
    )


def default_blueprint(scene: StaticScene | None = None) -> rrb.Blueprint:
    """The layout stored in every .rrd: the map on the left, time series on the right."""
    eye = None
    if scene is not None:
        xmin, ymin, xmax, ymax = scene.bounds
        cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
        span = max(xmax - xmin, ymax - ymin, 1.0)
        eye = rrb.EyeControls3D(
            position=[cx, cy - 1e-3 * span, 1.1 * span],  # straight down, y up on screen
            look_target=[cx, cy, 0.0],
            eye_up=[0.0, 1.0, 0.0],
        )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="Map", origin="/map", eye_controls=eye),
            rrb.Vertical(
                rrb.TimeSeriesView(name="Speed (m/s)", origin="/series/speed"),
                rrb.TimeSeriesView(name="Steering (rad)", origin="/series/steering"),
                rrb.TimeSeriesView(name="Lyapunov V(xi)", origin="/series/lyapunov"),
                rrb.TimeSeriesView(name="Planner & safety", origin="/series/scalars"),
                rrb.TextLogView(name="Events", origin="/events"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class RerunRecorder:
    """Writes ``recording.rrd`` headless (``path`` may be the file or its directory)."""

    # Buffered rows (all entities) per batch: a 20 s run is one batch, so each entity costs
    # one send_columns call (~0.4 ms each, ~25 entities); the bytes of buffered grids,
    # scans and trees bound the memory held meanwhile.
    FLUSH_ROWS = 16384
    FLUSH_BYTES = 32 << 20
    TRAIL_EVERY = 10  # truth samples per trail point (10 Hz at 100 Hz truth)

    def __init__(
        self,
        path: Path,
        *,
        every_n: int = 1,
        grid_period_s: float = 1.0,
        application_id: str = "sbamp-twin",
        recording_name: str | None = None,
    ) -> None:
        """``every_n`` thins scans, grids and DS fields (1 = all); ``grid_period_s`` is the
        least sim time between two grids in the map view (a changed grid is held back
        until then, the last one is sent at close): a grid is ~100 kB and the planner
        updates it at 4 Hz, which made grids 2/3 of the recording's bytes and cost."""
        path = Path(path)
        if path.is_dir():
            path = path / RRD_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.every_n = max(1, int(every_n))
        self.rec = rr.RecordingStream(application_id)
        self.rec.save(path)  # the blueprint (with the scene's camera) is sent by begin()
        if recording_name:
            self.rec.send_recording_name(recording_name)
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
        self._plans: list[tuple[float, int, np.ndarray, np.ndarray | None, np.ndarray, int]] = []
        # The true path driven so far, 1 in TRAIL_EVERY truth samples; redrawn with each plan.
        self._trail: list[tuple[float, float, float]] = []
        self._n_truth = 0
        self._bytes = 0
        self._rows = 0
        self._car_xy = np.zeros(2)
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
            self._truth, self._odom, self._cmd, self._fields = [], [], [], []
            self._scan_rows, self._scan_ranges = [], []
            self._grids, self._waypoints, self._plans = [], [], []
            self._scalars, self._rows, self._bytes = defaultdict(list), 0, 0
            if grids:
                self._send_grids(grids)
            if waypoints:
                a = np.asarray(waypoints, dtype=np.float64)
                xyz = np.column_stack((a[:, 2], a[:, 3], np.full(len(a), _Z_TOP)))
                colors = np.where(
                    a[:, 4:5] > 0, np.array([_COLOR["event"]]), np.array([_COLOR["waypoint"]])
                ).astype(np.uint8)
                cols = rr.Points3D.columns(positions=xyz, colors=colors)
                self._send_rows("map/waypoint", a, cols)
            if plans:
                self._send_plans(plans)
            if truth:
                a = np.asarray(truth, dtype=np.float64)
                n = len(a)
                half = 0.5 * a[:, 4]
                quat = np.column_stack((np.zeros(n), np.zeros(n), np.sin(half), np.cos(half)))
                xyz = np.column_stack((a[:, 2], a[:, 3], np.zeros(n)))
                self._send_rows(
                    "map/car", a, rr.Transform3D.columns(translation=xyz, quaternion=quat)
                )
                self._send_scalars("series/speed/actual", a, a[:, 5])
                self._send_scalars("series/steering/actual", a, a[:, 6])
            if odom:
                a = np.asarray(odom, dtype=np.float64)
                xyz = np.column_stack((a[:, 2], a[:, 3], np.full(len(a), _Z_TOP)))
                self._send_rows("map/odom", a, rr.Points3D.columns(positions=xyz))
                self._send_scalars("series/speed/odom", a, a[:, 4])
            if cmd:
                a = np.asarray(cmd, dtype=np.float64)
                self._send_scalars("series/speed/cmd", a, a[:, 2])
                self._send_scalars("series/steering/cmd", a, a[:, 3])
                self._send_scalars("series/lyapunov/V", a, a[:, 4])
                seg = a[:, 5:9]
                ok = np.isfinite(seg).all(axis=1)
                if ok.any():
                    z = np.full((int(ok.sum()), 2, 1), 3 * _Z_LINES)
                    strips = np.concatenate((seg[ok].reshape(-1, 2, 2), z), axis=2)
                    cols = rr.LineStrips3D.columns(strips=_equal_strips(strips))
                    self._send_rows("map/ds/segment", a[ok], cols)
                att = a[:, 9:11]
                ok = np.isfinite(att).all(axis=1)
                if ok.any():
                    xyz = np.column_stack((att[ok], np.full(int(ok.sum()), _Z_TOP)))
                    self._send_rows("map/ds/attractor", a[ok], rr.Points3D.columns(positions=xyz))
            if scans:
                self._send_scans(np.asarray(scans, dtype=np.float64), ranges)
            if fields:
                idx = np.array([(t, st) for t, st, _, _ in fields], dtype=np.float64)
                origins = np.concatenate([o for _, _, o, _ in fields])
                vectors = np.concatenate([v for _, _, _, v in fields])
                cols = rr.Arrows3D.columns(
                    origins=_xyz(origins, _Z_TOP), vectors=_xyz(vectors, 0.0)
                ).partition([len(o) for _, _, o, _ in fields])
                self._send_rows("map/ds/field", idx, cols)
            for entity, rows in scalars.items():
                a = np.asarray(rows, dtype=np.float64)
                self._send_scalars(entity, a, a[:, 2])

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
        xyz = np.empty((int(hit.sum()), 3), dtype=np.float32)
        ux = (cb * ct - sb * st).astype(np.float32)
        xyz[:, 0] = (rows[:, 2:3].astype(np.float32) + r * ux)[hit]
        uy = (sb * ct + cb * st).astype(np.float32)
        xyz[:, 1] = (rows[:, 3:4].astype(np.float32) + r * uy)[hit]
        xyz[:, 2] = _Z_TOP
        cols = rr.Points3D.columns(positions=xyz).partition(hit.sum(axis=1).tolist())
        self._send_rows("map/scan", rows, cols)

    def _send_grids(self, grids: list[tuple[float, int, OccupancyGrid]]) -> None:
        idx = np.array([(t, st) for t, st, _ in grids], dtype=np.float64)
        data = [np.ascontiguousarray(g.data).view(np.uint8).reshape(-1) for _, _, g in grids]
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
            translation=[[g.origin.x, g.origin.y, _Z_GRID] for _, _, g in grids],
            quaternion=[_quat_z(g.origin.theta) for _, _, g in grids],
        )
        self._send_rows("map/grid", idx, cols)

    def _send_plans(self, plans: list) -> None:
        idx = np.array([(t, st) for t, st, *_ in plans], dtype=np.float64)
        trees = [p[2] for p in plans]
        cols = rr.LineStrips3D.columns(strips=_equal_strips(np.concatenate(trees))).partition(
            [len(e) for e in trees]
        )
        self._send_rows("map/plan/tree", idx, cols)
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
        trail = np.asarray(self._trail, dtype=np.float32).reshape(-1, 3)
        ends = [p[5] for p in plans]
        if ends[-1] >= 2:
            strips = [trail[:n] for n in ends if n >= 2]
            cols = rr.LineStrips3D.columns(strips=strips)
            self._send_rows("map/trail", idx[[n >= 2 for n in ends]], cols)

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

    # ------------------------------------------------------------------ Recorder

    def begin(self, scene: StaticScene) -> None:
        with interrupt_deferred():
            self.rec.send_blueprint(default_blueprint(scene))
        self._log("map", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        boxes, cyls = _obstacle_archetypes(scene.walls, _COLOR["wall"], 0.25)
        self._log("map/walls/boxes", boxes, static=True)
        self._log("map/walls/cylinders", cyls, static=True)
        line = np.asarray(scene.centerline, dtype=np.float64).reshape(-1, 2)
        if scene.centerline_closed and len(line) > 1:
            line = np.vstack((line, line[:1]))
        self._log(
            "map/centerline",
            rr.LineStrips3D([_xyz(line, _Z_LINES)], radii=0.01, colors=_COLOR["centerline"]),
            static=True,
        )
        car = scene.car
        cx = 0.5 * car.length - car.rear_overhang  # footprint centre ahead of base_link
        self._log(
            "map/car/footprint",
            rr.Boxes3D(
                centers=[[cx, 0.0, 0.05]],
                half_sizes=[[0.5 * car.length, car.half_width, 0.05]],
                colors=_COLOR["car"],
            ),
            rr.Arrows3D(origins=[[0, 0, 0.1]], vectors=[[car.length - car.rear_overhang, 0, 0]]),
            static=True,
        )
        for series, color in (("cmd", (255, 140, 0)), ("actual", (60, 160, 255))):
            for quantity in ("speed", "steering"):
                self._log(
                    f"series/{quantity}/{series}",
                    rr.SeriesLines(colors=color, names=series),
                    static=True,
                )
        self._log("series/speed/odom", rr.SeriesLines(names="odom"), static=True)
        # Styles of the columnar entities, once: static components join every row.
        for entity, arch in (
            ("map/scan", rr.Points3D.from_fields(radii=0.02, colors=_COLOR["scan"])),
            ("map/odom", rr.Points3D.from_fields(radii=0.02, colors=_COLOR["odom"])),
            ("map/ds/attractor", rr.Points3D.from_fields(radii=0.07, colors=_COLOR["attractor"])),
            ("map/ds/segment", rr.LineStrips3D.from_fields(radii=0.02, colors=_COLOR["segment"])),
            ("map/ds/field", rr.Arrows3D.from_fields(radii=0.01, colors=_COLOR["field"])),
            ("map/plan/tree", rr.LineStrips3D.from_fields(radii=0.005, colors=_COLOR["tree"])),
            ("map/plan/path", rr.LineStrips3D.from_fields(radii=0.03, colors=_COLOR["path"])),
            ("map/plan/goal", rr.Points3D.from_fields(radii=0.06, colors=_COLOR["path"])),
            ("map/waypoint", rr.Points3D.from_fields(radii=0.08)),
            ("map/trail", rr.LineStrips3D.from_fields(radii=0.015, colors=_COLOR["car"])),
            (
                "map/grid",
                rr.GridMap.from_fields(colormap=rr.components.Colormap.RvizMap, opacity=0.8),
            ),
        ):
            self._log(entity, arch, static=True)
        self._log("series/lyapunov/V", rr.SeriesLines(names="V(xi)"), static=True)

    def set_time(self, t: float, step: int) -> None:
        self._t = float(t)
        self._step = int(step)

    def log_truth(self, pose: Pose2D, speed: float, steering: float) -> None:
        self._car_xy = pose.xy
        if self._n_truth % self.TRAIL_EVERY == 0:
            self._trail.append((pose.x, pose.y, 0.5 * _Z_LINES))
        self._n_truth += 1
        self._truth.append((self._t, self._step, pose.x, pose.y, pose.theta, speed, steering))
        self._count()

    def log_odometry(self, odom: Odometry) -> None:
        self._odom.append((self._t, self._step, odom.pose.x, odom.pose.y, odom.twist.vx))
        self._count()

    def log_scan(self, scan: Scan, laser_pose: Pose2D) -> None:
        self._n_scans += 1
        if (self._n_scans - 1) % self.every_n:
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
        edges = np.asarray(result.tree_edges, dtype=np.float32).reshape(-1, 2, 2)
        strips = np.concatenate((edges, np.full((len(edges), 2, 1), _Z_LINES, np.float32)), 2)
        path = None
        if result.path is not None and len(result.path) > 0:
            path = _xyz(result.path.points, 2 * _Z_LINES)
        goal = _xyz(result.goal, _Z_TOP).reshape(-1, 3)[:1]
        self._plans.append((self._t, self._step, strips, path, goal, len(self._trail)))
        self._bytes += strips.nbytes
        self._count()
        for key, value in (
            ("latency_s", result.compute_time_s),
            ("iterations", result.iterations),
            ("tree_size", result.tree_size),
            ("solved", float(result.solved)),
            ("cost", result.cost),
        ):
            self._scalar(f"series/scalars/planner/{key}", float(value))
        self._count()

    def log_command(self, command: DriveCommand, state: ControllerState) -> None:
        seg = _NAN4 if state.segment is None else tuple(np.ravel(state.segment).tolist())
        att = _NAN2 if state.attractor is None else tuple(np.ravel(state.attractor).tolist())
        self._cmd.append(
            (self._t, self._step, command.speed, command.steering_angle, state.lyapunov, *seg, *att)
        )
        self._n_fields += 1
        if len(state.field_points) and (self._n_fields - 1) % self.every_n == 0:
            points = np.array(state.field_points, dtype=np.float64).reshape(-1, 2)  # copies
            vectors = np.array(state.field_vectors, dtype=np.float64).reshape(-1, 2)
            self._fields.append((self._t, self._step, points, vectors))
            self._rows += 1
        self._count()

    def log_obstacles(self, obstacles: list[Obstacle]) -> None:
        boxes, cyls = _obstacle_archetypes(obstacles, _COLOR["obstacle"], 0.3)
        self._log("map/obstacles/boxes", boxes)
        self._log("map/obstacles/cylinders", cyls)

    def log_event(self, kind: str, text: str) -> None:
        level = "WARN" if kind in ("collision", "disturbance") else "INFO"
        self._log("events", rr.TextLog(f"[{kind}] {text}", level=level))
        self._log(
            f"map/events/{kind}",
            rr.Points3D(
                [[self._car_xy[0], self._car_xy[1], 2 * _Z_TOP]],
                radii=0.15,
                colors=_COLOR["event"],
                labels=kind,
            ),
        )

    def log_scalars(self, values: dict[str, float]) -> None:
        names = self._scalar_names
        for key, value in values.items():
            entity = names.get(key)
            if entity is None:
                parts = (rr.escape_entity_path_part(p) for p in str(key).split("/") if p)
                entity = names[key] = "series/scalars/" + "/".join(parts)
            self._scalar(entity, float(value))
        self._count()

    def close(self) -> None:
        """Send what is buffered, then flush and finish the file (footer included).

        Idempotent; a Ctrl-C arriving meanwhile is delivered after the file is complete.
        """
        if self.closed:
            return
        with interrupt_deferred():
            try:
                if self._held_grid is not None:  # the final map, not one up to a period old
                    self._add_grid(*self._held_grid)
                self.flush()
                self.rec.flush()
                self.rec.disconnect()  # drops the file sink: writes the footer
            finally:
                self.closed = True


def open_viewer(run_dir: Path) -> int:
    """Open the Rerun viewer on ``run_dir/recording.rrd`` (or on an .rrd path); returns the
    viewer's exit code."""
    run_dir = Path(run_dir)
    rrd = run_dir if run_dir.suffix == ".rrd" else run_dir / RRD_NAME
    if not rrd.is_file():
        raise UserInputError(
            f"no Rerun recording at {rrd}: run the scenario with recording on "
            "(record: {rerun: true}) or pass the run's output directory"
        )
    exe = shutil.which("rerun")
    cmd = [exe, str(rrd)] if exe else [sys.executable, "-m", "rerun", str(rrd)]
    return subprocess.call(cmd)


__all__ = ["RerunRecorder", "default_blueprint", "open_viewer"]
