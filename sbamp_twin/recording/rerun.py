"""``recording.rrd``: a run for the Rerun viewer, buffered and sent as columns.

Placement follows Rerun's documented conventions (see ``rerun_convert``): everything is in
the ``map`` frame, x right / y up; the layout is ``rerun_layout``, the look ``rerun_style``.

Cost: high-rate streams (truth, odometry, commands, DS field, scans, scalars) and events are
buffered (numbers in typed rows) and sent with ``send_columns`` in batches (one Arrow
conversion per batch, not per sample); static things are logged once with ``static=True``;
``every_n`` thins scans, grids and DS fields; grids are offered by the runtime as
``log_grid_from`` and built only when one is due (at most once per ``grid_period_s`` of sim
time, less often for maps of more than ``base.GRID_CELLS_PER_S`` cells, the map at the end
at close); an unchanged grid is not logged again. A flush hands the buffers as one
``RerunBatch`` to the writer (``rerun_writer``, whose columns ``rerun_send`` builds), in
this thread or in the writer process (``writer_host``); the trail is ``rerun_trail``.

Rates: by default the file holds what a person can see at replay speed, not every sample
(``VIEW_PERIODS``: scans at 4 Hz, trees at 1 Hz, the 100 Hz truth / odometry and 60 Hz
command series at <= 50 Hz, DS fields at 5 Hz, grids by ``base.GRID_CELLS_PER_S``), and
every stream keeps its first sample after an event (a disturbance or a collision is shown
with the very next scan, tree and grid);
``full_rate=True`` records every sample. Scans and trees are most of the bytes: their
points are rounded to ``rerun_convert.POSITION_QUANTUM_M`` (~1 mm) so the file's
compression can shrink them (raw float32 hits of a noisy lidar do not compress); deltas
would not help trees (an RRT* tree is rewired almost entirely between cycles).
"""

from __future__ import annotations

import math
import os
import re
import struct
import time
from collections import defaultdict
from pathlib import Path
from typing import ClassVar

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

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
from sbamp_twin.recording.base import (
    FIELD_PERIOD_S,
    RRD_NAME,
    GridSource,
    StaticScene,
    grid_period,
)
from sbamp_twin.recording.rerun_convert import quantized
from sbamp_twin.recording.rerun_send import EventRow
from sbamp_twin.recording.rerun_style import COLOR, FIELD_ARROW_OF_CAR_LENGTH, Z_TREE
from sbamp_twin.recording.rerun_trail import Trail
from sbamp_twin.recording.rerun_writer import RerunBatch
from sbamp_twin.recording.writer_host import make_link

_PLANNER_SERIES = tuple(
    f"series/planner/{k}" for k in ("latency_ms", "iterations", "tree_size", "solved", "cost")
)


# Rows of n float64 as bytes, for the row buffers: one call per row (array.extend of a
# tuple converts item by item: ~3x slower).
_PACK = {n: struct.Struct(f"={n}d").pack for n in (3, 5, 6, 7, 9)}
_NAN_BYTES = {k: np.full(k, np.nan).tobytes() for k in (2, 4)}


def _f64_bytes(a: np.ndarray | None, k: int) -> bytes:
    """``a``'s ``k`` values as float64 bytes in C order (NaN when there is none)."""
    if a is None:
        return _NAN_BYTES[k]
    if a.dtype != np.float64 or a.size != k:
        a = np.asarray(a, dtype=np.float64).reshape(k)
    return a.tobytes()


def _stacked(arrays: list[np.ndarray]) -> np.ndarray | None:
    """(K_i, 2) arrays as one (sum K_i, 2) float64 array (None for none)."""
    if not arrays:
        return None
    return np.concatenate([np.reshape(a, (-1, 2)) for a in arrays]).astype(np.float64, copy=False)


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
    PROCESS_FLUSH_ROWS = 2048  # the same, when the writer process encodes
    FLUSH_BYTES = 32 << 20
    PLAIN_SET_TIME = True  # set_time only stores t and step (see MultiRecorder)
    # Least sim time (s) between two recorded samples of a stream, unless ``full_rate``.
    VIEW_PERIODS: ClassVar[dict[str, float]] = {
        "scan": 0.25, "tree": 1.0, "truth": 0.02, "odom": 0.02, "cmd": 0.02,
        "field": FIELD_PERIOD_S,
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
        writer: str = "inline",
    ) -> None:
        """``every_n`` thins scans, grids and DS fields (1 = all); ``grid_period_s`` is the
        least sim time between two grids in the map view (a changed grid is held back
        until then, the last one is sent at close): a grid is ~100 kB and the planner
        updates it at 4 Hz, which made grids 2/3 of the recording's bytes and cost.
        Without ``recording_name`` the recording is named after the scene's scenario;
        ``full_rate`` records every sample instead of the viewer rates (``VIEW_PERIODS``);
        ``writer`` is where the file is encoded and written: "inline" (in the calling
        thread) or "process" (the writer process, ``writer_host``)."""
        path = Path(path)
        if path.is_dir():
            path = path / RRD_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.every_n = max(1, int(every_n))
        self.full_rate = bool(full_rate)
        self.periods = {k: 0.0 if full_rate else p for k, p in self.VIEW_PERIODS.items()}
        self._kept = dict.fromkeys(self.periods, -math.inf)  # sim time of the last kept
        # the same for the three 50-100 Hz streams, as attributes (checked inline per call)
        self._kept_truth = self._kept_odom = self._kept_cmd = -math.inf
        self._p_truth, self._p_odom, self._p_cmd = (
            self.periods["truth"], self.periods["odom"], self.periods["cmd"])
        if writer == "process":
            # a batch costs the run only its pickling: hand over ~4.5 s of rows at a time,
            # so the writer keeps up and the close waits for a small last batch only
            self.FLUSH_ROWS = self.PROCESS_FLUSH_ROWS
        self._link = make_link(writer, path.name, "rerun", {
            "path": os.path.abspath(path),  # (the writer process has a cwd of its own)
            "application_id": application_id,
            "recording_name": recording_name})
        self._scene: StaticScene | None = None
        self._start = (0.0, 0.0)
        self._t = 0.0
        self._step = 0
        # Row buffers: each row packed as float64 bytes while its values are hot in the cache,
        # joined at flush time (a list of tuples took ~1 us per row to convert there, its
        # floats scattered over the heap by then; one growing array('d') cost more in the
        # loop, reallocating as it grows).
        self._truth: list[bytes] = []  # t, step, x, y, theta, speed, steering
        self._odom: list[bytes] = []  # t, step, x, y, vx
        # t, step, speed, steer, V, DS segment (4), attractor (2); NaN: no reference
        self._cmd: list[bytes] = []
        # t, step, laser x, y, theta, angle_min, angle_increment, range_min, range_max
        self._scan_rows: list[bytes] = []
        self._scan_ranges: list[np.ndarray] = []
        self._field_rows: list[bytes] = []  # t, step, K
        self._field_points: list[np.ndarray] = []  # (K, 2) each, the state's own arrays
        self._field_vectors: list[np.ndarray] = []
        self._scalar_names: dict[str, str] = {}
        self._scalars: defaultdict[str, list[bytes]] = defaultdict(list)  # t, step, value
        self._grids: list[tuple[float, int, OccupancyGrid]] = []
        self._waypoints: list[bytes] = []  # t, step, x, y, ambiguous
        self._events: list[EventRow] = []
        # t, step, has a tree, path length (-1: none), goal x, y (NaN: none); the paths'
        # points (float64 bytes) and the trees' strips, of the plans that have them
        self._plans: list[bytes] = []
        self._plan_paths: list[bytes] = []
        self._plan_trees: list[np.ndarray] = []
        self.trail = Trail()  # the path driven, for the map
        self._n_events = 0
        self._bytes = 0
        self._rows = 0
        self._last_pose: Pose2D | None = None
        self._n_scans = self._n_grids = self._n_fields = 0
        self._last_grid: OccupancyGrid | None = None
        self._last_grid_t = -math.inf
        self._held_grid: tuple[float, int, OccupancyGrid] | None = None
        self._held_source: GridSource | None = None  # newest grid offered, not yet built
        self.grid_period_s = float(grid_period_s)
        self._grid_cells = 0  # of the last grid built: big maps are recorded less often
        self.closed = False

    # ------------------------------------------------------------------ plumbing

    def _count(self, rows: int = 1) -> None:
        self._rows += rows
        if self._rows >= self.FLUSH_ROWS or self._bytes >= self.FLUSH_BYTES:
            self.flush()

    def flush(self) -> None:
        """Hand every buffered sample to the writer, as one batch."""
        if self.closed or not self._rows:
            return
        # Few objects in a batch: its arrays stacked, its rows joined into bytes (the
        # writer process is sent a pickle of it, which costs ~5 us per array it holds).
        join = b"".join
        trail_rows, trail_points = self.trail.take()
        scans = self._scan_ranges
        ranges: np.ndarray | list[np.ndarray] = scans
        if scans and len({len(r) for r in scans}) == 1:
            ranges = np.stack(scans)
        trees = self._plan_trees
        batch = RerunBatch(
            truth=join(self._truth), odom=join(self._odom), cmd=join(self._cmd),
            scans=join(self._scan_rows), ranges=ranges,
            waypoints=join(self._waypoints),
            scalars={entity: join(rows) for entity, rows in self._scalars.items()},
            field_rows=join(self._field_rows),
            field_points=_stacked(self._field_points), field_vectors=_stacked(self._field_vectors),
            grids=self._grids, events=self._events, plans=join(self._plans),
            plan_paths=join(self._plan_paths),
            plan_trees=np.concatenate(trees) if trees else None,
            plan_tree_sizes=np.array([len(e) for e in trees]) if trees else None,
            trail_rows=trail_rows, trail_points=trail_points,
        )
        self._truth, self._odom, self._cmd = [], [], []
        self._field_rows, self._field_points, self._field_vectors = [], [], []
        self._events, self._scan_rows, self._scan_ranges = [], [], []
        self._grids, self._waypoints = [], []
        self._plans, self._plan_paths, self._plan_trees = [], [], []
        self._scalars, self._rows, self._bytes = defaultdict(list), 0, 0
        with interrupt_deferred():
            self._link.call("write", batch)

    def _due(self, stream: str) -> bool:
        """Keep this sample of ``stream``? (at most one per ``periods[stream]`` of sim time)"""
        if self._t + 1e-9 < self._kept[stream] + self.periods[stream]:
            return False
        self._kept[stream] = self._t
        return True

    # ------------------------------------------------------------------ Recorder

    def begin(self, scene: StaticScene) -> None:
        self._scene = scene
        longest = FIELD_ARROW_OF_CAR_LENGTH * scene.car.length
        if len(scene.centerline):
            self._start = (float(scene.centerline[0][0]), float(scene.centerline[0][1]))
        if not self.closed:
            with interrupt_deferred():
                self._link.call("begin", scene, self._start, longest)

    def set_time(self, t: float, step: int) -> None:
        # exactly these two assignments (PLAIN_SET_TIME): MultiRecorder may do them itself
        self._t = t
        self._step = step

    def log_truth(self, pose: Pose2D, speed: float, steering: float) -> None:
        # 100 Hz: the thinning test inline (no call), one packed row appended
        t, x, y, theta = self._t, pose.x, pose.y, pose.theta
        self._last_pose = pose
        self.trail.add(t, x, y, speed)
        if t + 1e-9 < self._kept_truth + self._p_truth:
            return
        self._kept_truth = t
        self._truth.append(_PACK[7](t, self._step, x, y, theta, speed, steering))
        self._rows += 1
        if self._rows >= self.FLUSH_ROWS or self._bytes >= self.FLUSH_BYTES:
            self.flush()

    def log_odometry(self, odom: Odometry) -> None:
        t = self._t
        if t + 1e-9 < self._kept_odom + self._p_odom:
            return
        self._kept_odom = t
        self._odom.append(_PACK[5](t, self._step, odom.pose.x, odom.pose.y, odom.twist.vx))
        self._rows += 1
        if self._rows >= self.FLUSH_ROWS or self._bytes >= self.FLUSH_BYTES:
            self.flush()

    def log_scan(self, scan: Scan, laser_pose: Pose2D) -> None:
        self._n_scans += 1
        if (self._n_scans - 1) % self.every_n or not self._due("scan"):
            return
        lp = laser_pose
        self._scan_rows.append(_PACK[9](self._t, self._step, lp.x, lp.y, lp.theta,
                                           scan.angle_min, scan.angle_increment,
                                           scan.range_min, scan.range_max))
        ranges = np.array(scan.ranges, dtype=np.float32)  # a copy
        self._scan_ranges.append(ranges)
        self._bytes += 3 * ranges.nbytes  # ~ the hits it becomes
        self._count()

    def log_grid(self, grid: OccupancyGrid) -> None:
        self._n_grids += 1
        if (self._n_grids - 1) % self.every_n:
            return
        if self._unchanged(grid):
            self._held_grid = None  # the viewer keeps showing the last one, still current
            return
        self._grid_cells = grid.data.size
        if self._t - self._last_grid_t < self._grid_period():
            self._held_grid = (self._t, self._step, grid)  # sent at close if still the latest
            return
        self._add_grid(self._t, self._step, grid)

    def log_grid_from(self, make: GridSource) -> None:
        """The grid of this instant, built by ``make`` only when one is due (the last one
        offered is built at close, as the final map)."""
        self._n_grids += 1
        if (self._n_grids - 1) % self.every_n:
            return
        if self._t - self._last_grid_t < self._grid_period():
            self._held_source, self._held_grid = make, None
            return
        self._held_source = None
        grid = make(self._t)
        self._grid_cells = grid.data.size
        if self._unchanged(grid):
            self._last_grid_t = self._t  # still current: the next check is a period later
            return
        self._add_grid(self._t, self._step, grid)

    def _grid_period(self) -> float:
        if self.full_rate:
            return self.grid_period_s
        return grid_period(self.grid_period_s, self._grid_cells)

    def _unchanged(self, grid: OccupancyGrid) -> bool:
        last = self._last_grid
        return (
            last is not None
            and last.data.shape == grid.data.shape
            and last.origin == grid.origin
            and np.array_equal(last.data, grid.data)
        )

    def _add_grid(self, t: float, step: int, grid: OccupancyGrid) -> None:
        self._last_grid, self._last_grid_t, self._held_grid = grid, t, None
        self._grids.append((t, step, grid))
        self._bytes += grid.data.nbytes
        self._count()

    def log_waypoint(self, waypoint: Waypoint) -> None:
        self._waypoints.append(
            _PACK[5](self._t, self._step, waypoint.x, waypoint.y, float(waypoint.ambiguous)))
        self._count()

    def log_plan(self, result: PlanResult) -> None:
        has_tree = 0.0  # the tree at the viewer rate; path and goal of every plan
        if self._due("tree"):
            edges = np.asarray(result.tree_edges).reshape(-1, 2, 2)
            strips = np.empty((len(edges), 2, 3), np.float32)  # (a concatenate: 2x slower)
            strips[..., :2] = quantized(edges.astype(np.float32))
            strips[..., 2] = Z_TREE
            self._plan_trees.append(strips)
            self._bytes += strips.nbytes
            has_tree = 1.0
        n_path = -1.0  # planar copies: placed in 3-D per batch (send_plans)
        if result.path is not None and len(result.path) > 0:
            points = np.asarray(result.path.points, dtype=np.float64).reshape(-1, 2)
            self._plan_paths.append(points.tobytes())
            n_path = float(len(points))
        goal = np.asarray(result.goal, dtype=np.float64).reshape(-1)
        gx, gy = (float(goal[0]), float(goal[1])) if len(goal) >= 2 else (math.nan, math.nan)
        self._plans.append(_PACK[6](self._t, self._step, has_tree, n_path, gx, gy))
        self._rows += self.trail.queue(self._t, self._step)
        self._count()
        scalars, t, step, pack = self._scalars, self._t, self._step, _PACK[3]
        for entity, value in zip(_PLANNER_SERIES, (
            1e3 * result.compute_time_s, result.iterations, result.tree_size,
            float(result.solved), result.cost,
        ), strict=True):
            scalars[entity].append(pack(t, step, value))
        self._rows += 5
        self._count()

    def log_command(self, command: DriveCommand, state: ControllerState) -> None:
        t = self._t
        if t + 1e-9 >= self._kept_cmd + self._p_cmd:
            self._kept_cmd = t
            cmd = self._cmd
            cmd.append(_PACK[5](t, self._step, command.speed, command.steering_angle,
                                state.lyapunov))
            cmd.append(_f64_bytes(state.segment, 4))  # (2, 2) row-major
            cmd.append(_f64_bytes(state.attractor, 2))
        self._n_fields += 1
        if (
            len(state.field_points)
            and (self._n_fields - 1) % self.every_n == 0
            and self._due("field")
        ):
            # the state's own arrays (sampled afresh by the controller): kept, scaled by the
            # writer
            self._field_rows.append(_PACK[3](self._t, self._step, len(state.field_points)))
            self._field_points.append(state.field_points)
            self._field_vectors.append(state.field_vectors)
            self._rows += 1
        self._count()

    def log_obstacles(self, obstacles: list[Obstacle]) -> None:
        if not self.closed:
            with interrupt_deferred():
                self._link.call("obstacles", self._t, self._step, list(obstacles))

    def log_event(self, kind: str, text: str) -> None:
        """One marker per event, kept for the rest of the run (collisions red, every other
        kind purple), on the ground under the car, labelled with the kind, the size and
        the time; the events table has the runner's whole text."""
        color = COLOR["collision"] if kind == "collision" else COLOR["disturbance"]
        self._kept = dict.fromkeys(self._kept, -math.inf)  # show the aftermath at once
        self._kept_truth = self._kept_odom = self._kept_cmd = -math.inf
        self._last_grid_t = -math.inf  # the next grid offered is taken
        car = self.car_pose or (0.0, 0.0, 0.0)
        # buffered, sent as columns at flush (with the wall-clock log_time a log call stamps)
        self._events.append((
            self._t, self._step, time.time_ns(), color, f"[{kind}] {text}",
            f"map/events/{self._n_events:03d}", _short_label(kind, text, self._t),
            car[0], car[1]))
        self._n_events += 1
        self._count(2)

    def log_scalars(self, values: dict[str, float]) -> None:
        names, scalars, t, step = self._scalar_names, self._scalars, self._t, self._step
        pack = _PACK[3]
        for key, value in values.items():
            entity = names.get(key)
            if entity is None:
                parts = (rr.escape_entity_path_part(p) for p in str(key).split("/") if p)
                entity = names[key] = "series/scalars/" + "/".join(parts)
            scalars[entity].append(pack(t, step, value))
        self._count(len(values))

    @property
    def car_pose(self) -> tuple[float, float, float] | None:
        """The last true pose logged (x, y, theta), if any."""
        p = self._last_pose
        return None if p is None else (p.x, p.y, p.theta)

    def final_blueprint(self) -> rrb.Blueprint | None:
        """A layout to send at close in place of ``begin``'s (None: keep that one); e.g. the
        screenshot script frames the car's last pose with it."""
        return None

    def finish(self) -> None:
        """Hand over what is buffered (and ``final_blueprint``, if any) and ask the writer
        to finish the file; ``close`` waits until it has. Later calls record nothing."""
        if self.closed:
            return
        with interrupt_deferred():
            try:
                if self._held_grid is not None:  # the final map, not one up to a period old
                    self._add_grid(*self._held_grid)
                if self._held_source is not None:  # the map as it is at the end
                    grid = self._held_source(self._t)
                    self._held_source = None
                    if not self._unchanged(grid):
                        self._add_grid(self._t, self._step, grid)
                self._rows += self.trail.queue(self._t, self._step)
                self.flush()
                final = self.final_blueprint()
                if final is not None:
                    self._link.call("final_blueprint", final)
            finally:
                self.closed = True
                self._link.finish()

    def close(self) -> None:
        """``finish``, then wait until the file is complete (footer included).

        Idempotent; a Ctrl-C arriving meanwhile is delivered after the file is complete.
        """
        with interrupt_deferred():
            try:
                self.finish()
            finally:
                self._link.close()


__all__ = ["RerunRecorder"]
