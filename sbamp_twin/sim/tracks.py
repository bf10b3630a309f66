"""The track registry: built-in worlds by name, user worlds by path, ROS maps on the fly.

A track is a MuJoCo world ``NAME.xml`` (floor in geom group 1, static walls in group 0)
with its centerline ``NAME.csv`` (f1tenth_racetracks format) next to it. ``load_track``
accepts a built-in name (``list_tracks()``), a path to a track ``.xml``, or a ROS
map_server ``.yaml``, which is imported into a cached world first (``map_import``).

``rasterize`` turns the wall rectangles into an ``OccupancyGrid`` in pure numpy (prior
maps, planner tests); ``distance_to_walls`` is the exact planar clearance to them.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from sbamp_twin.centerline import Centerline
from sbamp_twin.errors import TrackError
from sbamp_twin.messages import FloatArray, Obstacle, ObstacleShape, OccupancyGrid, Pose2D
from sbamp_twin.sim import map_import
from sbamp_twin.sim.model_files import models_dir as models_dir  # re-exported
from sbamp_twin.sim.model_files import tracks_dir
from sbamp_twin.sim.mujoco_warnings import install_warning_handler

log = logging.getLogger(__name__)


install_warning_handler()  # MuJoCo warnings to logging, not MUJOCO_LOG.TXT

BUILTIN_TRACKS = ("corridor_5x2", "straightaway", "indoor_loop")
WALL_GROUP = 0  # geom group of walls and run-time obstacles (what the lidar sees)
BOUNDS_MARGIN = 0.1  # m added around the walls' extent in Track.bounds


@dataclass(frozen=True)
class Track:
    """A loaded track: the world file, its centerline and its static walls from above."""

    name: str
    xml_path: Path
    centerline: Centerline
    walls: list[Obstacle]
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax of the walls + margin
    default_start: Pose2D  # first centerline point, facing along the line
    map_yaml: Path | None = None  # the ROS map this world was imported from, if any


def _load_builtin(name: str) -> Track:
    xml = tracks_dir() / f"{name}.xml"
    if not xml.is_file():
        raise TrackError(
            f"built-in track {name!r} not found at {xml}: reinstall sbamp-twin (its models "
            "are package data) or set SBAMP_TWIN_MODELS to a models directory"
        )
    return load_track(xml)


TRACKS: dict[str, Callable[[], Track]] = {n: partial(_load_builtin, n) for n in BUILTIN_TRACKS}
"""Built-in tracks by name -> factory (the files under ``models/tracks``)."""


def list_tracks() -> list[str]:
    """Built-in names plus any other ``models/tracks/NAME.xml`` that has a ``NAME.csv``
    (e.g. a map imported with ``sbamp-twin import-map MAP.yaml --out models/tracks/NAME.xml``)."""
    names = set(TRACKS)
    d = tracks_dir()
    if d.is_dir():
        names.update(p.stem for p in d.glob("*.xml") if p.with_suffix(".csv").is_file())
    return sorted(names)


def load_track(name_or_path: str | Path, *, centerline: str | Path | None = None) -> Track:
    """Load a track by built-in name, world ``.xml`` path or map_server ``.yaml`` path.

    ``centerline`` overrides the CSV next to the world; it is required for a ``.yaml``
    map (a map has no centerline of its own).
    """
    text = str(name_or_path)
    path = Path(text).expanduser()
    if path.suffix.lower() in (".yaml", ".yml"):
        return _load_map_yaml(path, centerline)
    if path.suffix.lower() == ".xml":
        return _load_xml(path, centerline)
    if text in TRACKS and centerline is None:
        return TRACKS[text]()
    if text in list_tracks():
        return _load_xml(tracks_dir() / f"{text}.xml", centerline)
    raise TrackError(
        f"unknown track {text!r}: use one of {', '.join(list_tracks())}, "
        "a path to a track .xml, or a ROS map_server .yaml"
    )


def _load_xml(xml_path: Path, centerline: str | Path | None, map_yaml: Path | None = None,
              name: str | None = None) -> Track:
    if not xml_path.is_file():
        raise TrackError(f"track world not found: {xml_path}")
    csv = Path(centerline).expanduser() if centerline is not None else xml_path.with_suffix(".csv")
    if not csv.is_file():
        raise TrackError(
            f"no centerline for {xml_path}: expected {csv} (x_m, y_m, w_tr_right_m, "
            "w_tr_left_m), or `centerline: PATH` in the scenario (centerline=PATH from Python)"
        )
    try:
        warn_if_slow(xml_path, xml_path.read_bytes().count(b"<geom"))  # cheap: no parsing
    except OSError:
        pass  # MuJoCo's load reports it
    walls = walls_from_xml(xml_path)
    # a centerline without widths (a race line, logged waypoints) is measured on the walls
    line = Centerline.from_csv(csv, measure_widths=partial(free_widths, walls) if walls
                               else None)
    bounds = walls_bounds(walls, fallback=line)
    warn_if_slow(xml_path, len(walls), bounds)
    heading = float(line.headings()[0])
    start = Pose2D(float(line.points[0, 0]), float(line.points[0, 1]), heading)
    return Track(
        name=name or xml_path.stem,
        xml_path=xml_path.resolve(),
        centerline=line,
        walls=walls,
        bounds=bounds,
        default_start=start,
        map_yaml=map_yaml,
    )


def cache_dir() -> Path:
    """Where imported maps are written: ``$SBAMP_TWIN_CACHE`` or ~/.cache/sbamp-twin/maps."""
    env = os.environ.get("SBAMP_TWIN_CACHE")
    if env:
        return Path(env).expanduser()
    return Path(os.environ.get("XDG_CACHE_HOME", "~/.cache")).expanduser() / "sbamp-twin" / "maps"


def _load_map_yaml(yaml_path: Path, centerline: str | Path | None) -> Track:
    # Imported lazily: map_import needs Pillow only for .png maps.
    if centerline is None:
        raise TrackError(
            f"{yaml_path}: a map_server map has no centerline; give one with "
            "`centerline: PATH` in the scenario (centerline=PATH from Python), a CSV of "
            "x_m, y_m, w_tr_right_m, w_tr_left_m as f1tenth_racetracks has"
        )
    if not yaml_path.is_file():
        raise TrackError(f"map yaml not found: {yaml_path}")
    m = map_import.read_map(yaml_path)
    # Key the cached world on the map's content, so an edited map is re-imported.
    digest = hashlib.sha1(
        yaml_path.read_bytes() + m.image_path.read_bytes(), usedforsecurity=False
    ).hexdigest()[:12]
    out = cache_dir() / f"{yaml_path.stem}-{digest}.xml"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".{os.getpid()}.tmp.xml")
        map_import.write_world(m, tmp)
        tmp.replace(out)  # atomic: parallel sweep workers may import the same map
    return _load_xml(out, centerline, map_yaml=yaml_path.resolve(), name=yaml_path.stem)


_warned_slow: set[tuple[Path, float]] = set()  # (world, its mtime): said once per process


def warn_if_slow(xml_path: Path, n_geoms: int,
                 bounds: tuple[float, float, float, float] | None = None) -> None:
    """Say once per process (a sweep or a benchmark builds many worlds) that a run on this
    world takes long to set up (``map_import.setup_estimate_s``). Without ``bounds`` (before
    the walls are read) only MuJoCo's compile is estimated: it is the slow part of loading
    a world of tens of thousands of geoms, said before it starts."""
    w = h = 0.0
    if bounds is not None:
        w, h = bounds[2] - bounds[0], bounds[3] - bounds[1]
    setup = map_import.setup_estimate_s(n_geoms, w * h)
    if setup <= map_import.SLOW_SETUP_S:
        return
    try:
        key = (xml_path.resolve(), xml_path.stat().st_mtime)
    except OSError:
        return
    if key in _warned_slow:
        return
    _warned_slow.add(key)
    where = f" over {w:.0f} m x {h:.0f} m" if bounds is not None else ""
    log.warning("%s: %s wall geoms%s: a run on it takes about %.0f s to set up (MuJoCo's "
                "compile grows with the square of the geom count, the lidar's wall field "
                "and the track checks with the map's area); a cropped map or a larger "
                "import-map --min-cells sets up faster", xml_path.name, f"{n_geoms:,}",
                where, setup)


# -- walls ------------------------------------------------------------------------------
def walls_from_xml(xml_path: str | Path) -> list[Obstacle]:
    """The static group-0 box and cylinder geoms of the world body, seen from above.

    MuJoCo compiles the file, so defaults, frames and any rotation syntax are honoured.
    """
    try:
        model = mujoco.MjModel.from_xml_path(str(xml_path))
    except ValueError as exc:
        raise TrackError(f"{xml_path}: MuJoCo cannot load this world: {exc}") from None
    walls = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != 0 or model.geom_group[g] != WALL_GROUP:
            continue
        gtype = model.geom_type[g]
        shape: ObstacleShape
        if gtype == mujoco.mjtGeom.mjGEOM_BOX:
            shape, half = "box", (float(model.geom_size[g, 0]), float(model.geom_size[g, 1]))
        elif gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
            r = float(model.geom_size[g, 0])
            shape, half = "cylinder", (r, r)
        else:
            continue
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, model.geom_quat[g])
        yaw = math.atan2(mat[3], mat[0])
        pos = model.geom_pos[g]
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom_{g}"
        walls.append(Obstacle(name, shape, Pose2D(float(pos[0]), float(pos[1]), yaw), half))
    return walls


def _corners(o: Obstacle) -> FloatArray:
    hx, hy = o.half_extents
    if o.shape == "cylinder":
        return np.array([[o.pose.x - hx, o.pose.y - hx], [o.pose.x + hx, o.pose.y + hx]])
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return o.pose.transform_points(local)


def walls_bounds(walls: Sequence[Obstacle], margin: float = BOUNDS_MARGIN,
                 fallback: Centerline | None = None) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) of the walls plus ``margin``; of the centerline and its
    widths when there are no walls."""
    if walls:
        pts = np.vstack([_corners(o) for o in walls])
    elif fallback is not None:
        w = float(max(fallback.w_left.max(), fallback.w_right.max()))
        pts = np.vstack((fallback.points - w, fallback.points + w))
    else:
        raise TrackError("cannot compute bounds: no walls and no centerline")
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def distance_to_walls(xy: FloatArray, walls: Sequence[Obstacle]) -> FloatArray:
    """(N, 2) points -> (N,) planar distance to the nearest wall (0 inside one)."""
    p = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    best = np.full(p.shape[0], np.inf)
    for o in walls:
        d = p - o.pose.xy
        if o.shape == "cylinder":
            dist = np.maximum(np.linalg.norm(d, axis=1) - o.half_extents[0], 0.0)
        else:
            c, s = math.cos(o.pose.theta), math.sin(o.pose.theta)
            local = np.column_stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]))
            out = np.maximum(np.abs(local) - np.asarray(o.half_extents), 0.0)
            dist = np.linalg.norm(out, axis=1)
        best = np.minimum(best, dist)
    return best


MAX_MEASURED_WIDTH_M = 5.0  # free width measured from the walls: at most this (open space)
WIDTH_RASTER_MAX_CELLS = 4_000_000  # the walls' raster for it: 5 cm, coarser on big maps


def free_widths(walls: Sequence[Obstacle], points: FloatArray, normals: FloatArray
                ) -> tuple[FloatArray, FloatArray]:
    """The free width to the right and to the left of each point: how far one can go along
    the unit left normal (negated for the right) before a wall or the walls' extent, on a
    raster of the walls, at most ``MAX_MEASURED_WIDTH_M`` (0 for a point inside a wall)."""
    bounds = walls_bounds(walls)
    xmin, ymin, xmax, ymax = bounds
    res = max(0.05, math.sqrt((xmax - xmin) * (ymax - ymin) / WIDTH_RASTER_MAX_CELLS))
    occupied = rasterize(walls, resolution=res, bounds=bounds).data > 0
    rows_n, cols_n = occupied.shape
    steps = np.arange(math.ceil(MAX_MEASURED_WIDTH_M / res) + 1) * res  # (K,) along a normal
    widths = []
    for side in (-1.0, 1.0):  # right, then left
        out = np.empty(len(points))
        for i in range(0, len(points), 2000):  # (chunk, K, 2) samples at a time
            q = (points[i:i + 2000, None, :]
                 + side * normals[i:i + 2000, None, :] * steps[None, :, None])
            col = np.floor((q[..., 0] - xmin) / res).astype(np.int64)
            row = np.floor((q[..., 1] - ymin) / res).astype(np.int64)
            inside = (col >= 0) & (col < cols_n) & (row >= 0) & (row < rows_n)
            hit = ~inside | occupied[np.where(inside, row, 0), np.where(inside, col, 0)]
            first = np.where(hit.any(axis=1), hit.argmax(axis=1), len(steps))
            # the wall begins between the last free sample and the first hit
            out[i:i + 2000] = np.where(first < len(steps),
                                       np.maximum(steps[np.minimum(first, len(steps) - 1)]
                                                  - 0.5 * res, 0.0), MAX_MEASURED_WIDTH_M)
        widths.append(np.minimum(out, MAX_MEASURED_WIDTH_M))
    return widths[0], widths[1]


# -- rasterization ----------------------------------------------------------------------
def rasterize(
    track_or_walls: Track | Sequence[Obstacle],
    resolution: float = 0.05,
    bounds: tuple[float, float, float, float] | None = None,
    stamp: float = 0.0,
) -> OccupancyGrid:
    """An occupancy grid (0 free, 100 occupied) of the walls, origin at the bounds' min.

    A cell is occupied when its square overlaps a wall by more than a hair (exact
    separating-axis test for rotated boxes, closest point for cylinders), so walls
    thinner than a cell still leave no gap and faces on cell edges mark no extra row.
    """
    if isinstance(track_or_walls, Track):
        walls: Sequence[Obstacle] = track_or_walls.walls
        bounds = bounds or track_or_walls.bounds
    else:
        walls = track_or_walls
        bounds = bounds or walls_bounds(walls)
    if resolution <= 0:
        raise TrackError(f"rasterize: resolution must be > 0 m, got {resolution}")
    xmin, ymin, xmax, ymax = bounds
    width = max(1, math.ceil((xmax - xmin) / resolution - 1e-9))
    height = max(1, math.ceil((ymax - ymin) / resolution - 1e-9))
    data = np.zeros((height, width), dtype=np.int8)
    eps = 1e-6 * resolution
    half = 0.5 * resolution
    for o in walls:
        lo, hi = _corners(o).min(axis=0), _corners(o).max(axis=0)
        # Cells overlapping the shape's axis-aligned box: this is the SAT on the grid axes.
        c0 = max(0, math.floor((lo[0] - xmin + eps) / resolution))
        c1 = min(width, math.ceil((hi[0] - xmin - eps) / resolution))
        r0 = max(0, math.floor((lo[1] - ymin + eps) / resolution))
        r1 = min(height, math.ceil((hi[1] - ymin - eps) / resolution))
        if c0 >= c1 or r0 >= r1:
            continue
        cx = xmin + (np.arange(c0, c1) + 0.5) * resolution - o.pose.x
        cy = ymin + (np.arange(r0, r1) + 0.5) * resolution - o.pose.y
        dx, dy = np.meshgrid(cx, cy)  # (rows, cols) offsets of cell centres from the shape
        if o.shape == "cylinder":
            # Distance from the circle's centre to the nearest point of each cell square.
            qx = np.maximum(np.abs(dx) - half, 0.0)
            qy = np.maximum(np.abs(dy) - half, 0.0)
            hit = qx * qx + qy * qy < (o.half_extents[0] - eps) ** 2
        else:
            c, s = math.cos(o.pose.theta), math.sin(o.pose.theta)
            reach = half * (abs(c) + abs(s))  # the cell's half-extent projected on box axes
            hx, hy = o.half_extents
            hit = (np.abs(c * dx + s * dy) < hx + reach - eps) & (
                np.abs(-s * dx + c * dy) < hy + reach - eps
            )
        block = data[r0:r1, c0:c1]
        block[hit] = 100
    return OccupancyGrid(stamp, resolution, Pose2D(xmin, ymin, 0.0), data)
