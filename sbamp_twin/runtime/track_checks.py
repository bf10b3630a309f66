"""A scenario checked against the track it runs on, before any output file is opened.

The scenario's own validation (``scenario.py``) checks every number on its own: finite,
in a physical range. What only the loaded map can say is checked here, for any track
(built-in, a world .xml, an imported ROS map; closed loops and open lines alike):

- ``grid.resolution``: the planner grid over the map's extent must fit in memory;
- ``centerline``: most of its points must lie in the map's free space (a centerline in
  another frame than the map, or of another map, is a user mistake, not a run);
- the start (``start``, ``start_s`` or the first centerline point): on the map, in the
  free space the centerline runs through, the car's footprint clear of every wall;
  ``start_s`` on an open centerline must leave room to drive before its end;
- scripted teleports and ``pose_jump`` offsets: where one lands depends on where the car
  is when it fires, so it is refused when it lands outside the map (or, for a teleport,
  in a wall or outside the track's free space) from every place on the track the car
  can drive (the centerline and its free width); the run warns if one still lands badly;
- ``spawn_obstacle`` / ``move_obstacle`` poses: their centre in the track's free space.

Two things only warn (the run may still work): a centerline that runs closer to the walls
than the car's half width plus ``TIGHT_CLEARANCE_M`` along much of its length (a race line
given as the centerline: the car cannot follow it without braking for the wall beside it),
and a start whose footprint is closer than ``TIGHT_CLEARANCE_M`` to a wall (the emergency
brake can hold a car that close where it stands).

Every error names the file and the field, e.g. ``field 'disturbances.2.dy'``, on one line
(the CLI exits with code 2). The track's free space is a raster of the walls: the free
cells connected to the centerline (``TrackSpace``).
"""

from __future__ import annotations

import hashlib
import logging
import math
import struct
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import label

from sbamp_twin.centerline import Centerline
from sbamp_twin.errors import ScenarioError, UserInputError
from sbamp_twin.messages import FloatArray, Obstacle, Pose2D
from sbamp_twin.params import CarParams
from sbamp_twin.runtime.config import StackConfig
from sbamp_twin.runtime.faults import PoseJump
from sbamp_twin.scenario import MoveObstacle, Scenario, SpawnObstacle, Teleport
from sbamp_twin.sim.tracks import Track, distance_to_walls, rasterize

# A planner grid larger than this is refused before anything is allocated: ~11 bytes per
# cell in the mapper alone (~275 MB), a 250 m x 250 m map at 5 cm.
MAX_GRID_CELLS = 25_000_000
END_MARGIN_M = 0.25  # an open-line run ends this far before the line's end (sim_runner)
SPACE_RESOLUTION_M = 0.05  # the free-space raster; coarser on maps larger than ...
SPACE_MAX_CELLS = 4_000_000  # ... this many cells (~36 MB of labels)
MIN_CENTERLINE_ON_MAP = 0.5  # share of centerline points that must lie in free space
SAMPLE_SPACING_M = 0.1  # where the car can be: along the centerline and across its width
# Body clearance (m) below which a start or a stretch of centerline is warned about, and
# the share of the centerline that may run that tight before it is (a tight corner may).
TIGHT_CLEARANCE_M = 0.1
TIGHT_SHARE = 0.05

log = logging.getLogger(__name__)


def check_grid_size(track: Track, config: StackConfig, source: str) -> None:
    """Refuse a planner grid too large to allocate, naming the fields that make it so."""
    xmin, ymin, xmax, ymax = track.bounds
    res = config.grid.resolution
    width, height = xmax - xmin, ymax - ymin
    if not all(math.isfinite(v) for v in (width, height, res)) or res <= 0:
        raise UserInputError(f"{source}: track {track.name!r} has non-finite bounds "
                             f"{track.bounds} or grid.resolution {res}")
    cells = math.ceil(width / res) * math.ceil(height / res)
    if cells > MAX_GRID_CELLS:
        raise UserInputError(
            f"{source}: field 'grid.resolution': {res:g} m over track {track.name!r} "
            f"({width:.4g} x {height:.4g} m) needs {cells:.3g} cells, more than "
            f"{MAX_GRID_CELLS:,}; use a coarser grid.resolution or a smaller map "
            "(check the map's resolution)")


@dataclass(frozen=True)
class TrackSpace:
    """The free space of a track that its centerline runs through, as a raster.

    ``free[row, col]`` is True for a cell that overlaps no wall and is connected (4-way)
    to a free cell on the centerline: a pose outside it is outside the map, in a wall, or
    in a room the car cannot reach from the track.
    """

    free: np.ndarray  # (rows, cols) bool
    origin: tuple[float, float]  # x, y of the raster's lower-left corner (m)
    resolution: float
    centerline_share: float  # share of centerline points that lie in free cells

    @classmethod
    def of(cls, track: Track) -> TrackSpace:
        """The track's free space; the last one is kept by what it was made of, so trial
        after trial of a sweep on one map (each loads its own Track) rasterises it once."""
        key = _track_digest(track)
        space = _LAST_SPACE.get(key)
        if space is None:
            space = cls._build(track)
            _LAST_SPACE.clear()  # keep one: a big map's raster is MBs
            _LAST_SPACE[key] = space
        return space

    @classmethod
    def _build(cls, track: Track) -> TrackSpace:
        xmin, ymin, xmax, ymax = track.bounds
        area = max((xmax - xmin) * (ymax - ymin), 1e-9)
        res = max(SPACE_RESOLUTION_M, math.sqrt(area / SPACE_MAX_CELLS))
        occupied = rasterize(track.walls, resolution=res, bounds=track.bounds).data > 0
        components, _ = label(~occupied)
        space = cls(np.zeros_like(occupied), (xmin, ymin), res, 0.0)
        rows, cols, inside = space._cells(track.centerline.points)
        ids = np.zeros(len(rows), dtype=components.dtype)
        ids[inside] = components[rows[inside], cols[inside]]
        keep = np.unique(ids[ids > 0])
        free = np.isin(components, keep) if keep.size else np.zeros_like(occupied)
        return cls(free, (xmin, ymin), res, float(np.mean(ids > 0)))

    def _cells(self, xy: FloatArray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        with np.errstate(invalid="ignore"):
            col = np.floor((p[:, 0] - self.origin[0]) / self.resolution)
            row = np.floor((p[:, 1] - self.origin[1]) / self.resolution)
        rows_n, cols_n = self.free.shape
        inside = (col >= 0) & (col < cols_n) & (row >= 0) & (row < rows_n)
        return (np.where(inside, row, 0).astype(np.int64),
                np.where(inside, col, 0).astype(np.int64), inside)

    def contains(self, xy: FloatArray) -> np.ndarray:
        """(N, 2) points -> (N,) True where a point lies in the track's free space."""
        rows, cols, inside = self._cells(xy)
        return inside & self.free[rows, cols]

    def on_map(self, xy: FloatArray) -> np.ndarray:
        """(N, 2) points -> (N,) True where a point lies within the map's extent."""
        return self._cells(xy)[2]


_LAST_SPACE: dict[bytes, TrackSpace] = {}


def _track_digest(track: Track) -> bytes:
    """Walls, centerline and bounds of ``track``, bit for bit (what ``TrackSpace`` reads)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(struct.pack("<4d", *track.bounds))
    h.update(np.ascontiguousarray(track.centerline.points, dtype=np.float64).tobytes())
    for w in track.walls:
        h.update(w.shape.encode())
        h.update(struct.pack("<5d", w.pose.x, w.pose.y, w.pose.theta, *w.half_extents))
    return h.digest()


def drivable_samples(centerline: Centerline, space: TrackSpace
                     ) -> tuple[FloatArray, FloatArray]:
    """Places the car can be while it drives the track, with the local heading of the
    line: points along the centerline and across its free width (right to left), every
    ``SAMPLE_SPACING_M``, kept where they lie in the free space. Returns (N, 2), (N,)."""
    n = max(2, math.ceil(centerline.length / SAMPLE_SPACING_M))
    s = np.linspace(0.0, centerline.length, n, endpoint=not centerline.closed)
    pts = np.array([centerline.point_at(v) for v in s])
    idx = np.array([centerline.project(p)[2] for p in pts])
    heading = centerline.headings()[idx]
    normal = np.column_stack((-np.sin(heading), np.cos(heading)))
    width = float(max(centerline.w_left.max(), centerline.w_right.max()))
    offsets = np.arange(-width, width + 1e-9, SAMPLE_SPACING_M)
    xy, th = [], []
    for off in offsets:
        ok = (off <= centerline.w_left[idx] + 1e-9) & (-off <= centerline.w_right[idx] + 1e-9)
        xy.append(pts[ok] + off * normal[ok])
        th.append(heading[ok])
    xy_all, th_all = np.vstack(xy), np.concatenate(th)
    keep = space.contains(xy_all)
    return xy_all[keep], th_all[keep]


def footprint_clearance(pose: Pose2D, car: CarParams, walls: list[Obstacle]) -> float:
    """The car's planar clearance to the walls at ``pose``: 0 when it touches or overlaps
    one, also a small wall wholly inside the footprint (an imported map's clutter)."""
    outline = pose.transform_points(car.footprint_outline(0.05))
    clearance = float(distance_to_walls(outline, walls).min()) if walls else math.inf
    if walls:
        centres = np.array([w.pose.xy for w in walls]) - pose.xy
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        lx, ly = c * centres[:, 0] + s * centres[:, 1], -s * centres[:, 0] + c * centres[:, 1]
        x0, x1 = -car.rear_overhang, car.length - car.rear_overhang
        if np.any((lx > x0) & (lx < x1) & (np.abs(ly) < car.half_width)):
            clearance = 0.0
    return clearance


def check_scenario_on_track(scenario: Scenario, track: Track, config: StackConfig,
                            space: TrackSpace | None = None) -> TrackSpace:
    """Every check of the module docstring; raises ``ScenarioError`` naming the field.
    Returns the track's free space (pass it back in to check more scenarios on it)."""
    src = scenario.source or "<scenario>"
    check_grid_size(track, config, src)
    space = space or TrackSpace.of(track)
    cl = track.centerline
    if space.centerline_share < MIN_CENTERLINE_ON_MAP:
        field = "centerline" if scenario.centerline is not None else "track"
        raise ScenarioError(
            f"{src}: field '{field}': only {space.centerline_share:.0%} of the centerline's "
            f"{len(cl)} points lie in the free space of map {track.name!r} (bounds "
            f"{_fmt_bounds(track.bounds)}); is the centerline in the map's frame (origin, "
            "resolution)?")
    _check_start(scenario, track, config.car, space, src)
    _warn_tight_centerline(scenario, track, config.car, src)
    samples: tuple[FloatArray, FloatArray] | None = None
    for i, d in enumerate(scenario.disturbances):
        if isinstance(d, Teleport | PoseJump):
            if samples is None:
                samples = drivable_samples(cl, space)
            _check_offset(d, i, samples, space, track, src)
        elif isinstance(d, SpawnObstacle | MoveObstacle):
            xy = np.array([[d.pose.x, d.pose.y]])
            if not space.contains(xy)[0]:
                where = ("outside the map" if not space.on_map(xy)[0]
                         else "in a wall or outside the free space")
                raise ScenarioError(
                    f"{src}: field 'disturbances.{i}.pose': obstacle {d.name!r} at "
                    f"({d.pose.x:g}, {d.pose.y:g}) is {where} of track {track.name!r} "
                    f"(bounds {_fmt_bounds(track.bounds)})")
    return space


def _check_start(scenario: Scenario, track: Track, car: CarParams, space: TrackSpace,
                 src: str) -> None:
    cl = track.centerline
    if scenario.start is not None:
        field = "start"
        pose = Pose2D(scenario.start.x, scenario.start.y, scenario.start.theta)
    elif scenario.start_s is not None:
        field = "start_s"
        s = scenario.start_s
        if not cl.closed:
            end = cl.length - (END_MARGIN_M if scenario.stop_at_end else 0.0)
            if s >= end:
                why = (f" (the run ends {END_MARGIN_M:g} m before the end; stop_at_end)"
                       if scenario.stop_at_end else "")
                raise ScenarioError(
                    f"{src}: field 'start_s': {s:g} m is past the end of the open centerline "
                    f"of track {track.name!r}: it must be less than {end:.4g} m"
                    f"{why}")
        xy = cl.point_at(s)
        _, _, i = cl.project(xy)
        pose = Pose2D(float(xy[0]), float(xy[1]), float(cl.headings()[i]))
    else:
        field = "centerline" if scenario.centerline is not None else "track"
        pose = track.default_start
    what = {"start": "the start pose", "start_s": f"the start at start_s={scenario.start_s}",
            }.get(field, "the start (the centerline's first point)")
    at = f"({pose.x:.4g}, {pose.y:.4g}, theta {pose.theta:.3g})"
    if not space.on_map(pose.xy)[0]:
        raise ScenarioError(f"{src}: field '{field}': {what} {at} is outside the map of "
                            f"track {track.name!r} (bounds {_fmt_bounds(track.bounds)})")
    if not space.contains(pose.xy)[0]:
        raise ScenarioError(f"{src}: field '{field}': {what} {at} is in a wall or outside "
                            f"the free space of track {track.name!r} that its centerline "
                            "runs through")
    clearance = footprint_clearance(pose, car, track.walls)
    if clearance <= 0.0:
        raise ScenarioError(f"{src}: field '{field}': at {what} {at} the car's footprint "
                            f"overlaps a wall of track {track.name!r}; move it into the "
                            "free space")
    if clearance < TIGHT_CLEARANCE_M:
        log.warning("%s: field '%s': at %s %s the car is %.3f m from a wall of track %r: "
                    "the emergency brake may hold it there (start it %g m or more clear)",
                    src, field, what, at, clearance, track.name, TIGHT_CLEARANCE_M)


def _warn_tight_centerline(scenario: Scenario, track: Track, car: CarParams,
                           src: str) -> None:
    """Warn when the centerline's free width (given, or measured from the walls) leaves
    the car less than ``TIGHT_CLEARANCE_M`` along more than ``TIGHT_SHARE`` of it."""
    cl = track.centerline
    if len(cl) < 2:
        return
    free = np.minimum(cl.w_left, cl.w_right) - car.half_width
    tight = free < TIGHT_CLEARANCE_M
    seg = np.hypot(*np.diff(cl.points, axis=0).T)
    share = float(seg[tight[:-1]].sum() / max(seg.sum(), 1e-9))
    if share <= TIGHT_SHARE:
        return
    worst = int(np.argmin(free))
    at = f"s = {float(cl.arc_length[worst]):.1f} m"
    closest = (f"{float(free[worst]):.3f} m at {at}" if free[worst] > 0.0
               else f"at {at} the car would overlap one")
    field = "centerline" if scenario.centerline is not None else "track"
    log.warning("%s: field '%s': along %.0f%% of its length the centerline leaves the car less "
                "than %g m to a wall (%s): the car cannot follow it there without braking "
                "for the wall; a race line? SBAMP drives best along the middle of the track",
                src, field, 100 * share, TIGHT_CLEARANCE_M, closest)


def _check_offset(d: Teleport | PoseJump, i: int, samples: tuple[FloatArray, FloatArray],
                  space: TrackSpace, track: Track, src: str) -> None:
    """A teleport (or a localisation jump) that fits from nowhere on the track."""
    xy, heading = samples
    if not len(xy):
        return  # no drivable place known (nothing to compare with); the start check ran
    dx, dy = d.dx, d.dy
    if isinstance(d, Teleport) and d.frame == "track":
        c, s = np.cos(heading), np.sin(heading)
        landing = xy + np.column_stack((c * dx - s * dy, s * dx + c * dy))
    else:
        landing = xy + np.array([dx, dy])
    if isinstance(d, PoseJump):
        if space.on_map(landing).any():
            return
        where = "outside the map"
    else:
        if space.contains(landing).any():
            return
        where = ("outside the map" if not space.on_map(landing).any()
                 else "in a wall or outside the free space")
    field = "dy" if abs(dy) >= abs(dx) else "dx"
    frame = f" ({d.frame} frame)" if isinstance(d, Teleport) else ""
    raise ScenarioError(
        f"{src}: field 'disturbances.{i}.{field}': {d.kind} by (dx, dy) = ({dx:g}, {dy:g}) m"
        f"{frame} lands {where} from every place on track {track.name!r} the car can "
        f"drive (bounds {_fmt_bounds(track.bounds)})")


def crosses_wall(start: Pose2D, end: Pose2D, walls: list[Obstacle],
                 spacing: float = 0.02) -> bool:
    """Whether the straight way of the car's reference point from ``start`` to ``end``
    passes through a wall (sampled every ``spacing`` m, thinner than any map's cell)."""
    a, b = start.xy, end.xy
    n = math.ceil(float(np.linalg.norm(b - a)) / spacing)
    if n == 0 or not walls:
        return False
    pts = a + (np.arange(1, n + 1)[:, None] / n) * (b - a)
    return bool(np.any(distance_to_walls(pts, walls) <= 0.0))


def landing_problem(pose: Pose2D, car: CarParams, track: Track, space: TrackSpace,
                    obstacles: list[Obstacle]) -> str | None:
    """Why a pose the car is about to be teleported to is bad (None: it is fine)."""
    if not space.on_map(pose.xy)[0]:
        return "outside the map"
    if footprint_clearance(pose, car, [*track.walls, *obstacles]) <= 0.0:
        return "with the car's footprint in a wall or an obstacle"
    if not space.contains(pose.xy)[0]:
        return "outside the track's free space"
    return None


def _fmt_bounds(b: tuple[float, float, float, float]) -> str:
    return f"x {b[0]:.3g}..{b[2]:.3g} m, y {b[1]:.3g}..{b[3]:.3g} m"

