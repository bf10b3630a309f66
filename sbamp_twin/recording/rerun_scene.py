"""What does not change in a run, logged once (static) into ``recording.rrd``: the map
frame, walls, centerline, the car's footprint and lidar, and the look of every stream."""

from __future__ import annotations

import functools

import numpy as np
import rerun as rr

from sbamp_twin.recording.base import StaticScene
from sbamp_twin.recording.rerun_convert import obstacle_archetypes, xyz
from sbamp_twin.recording.rerun_layout import FOLLOW_BOX, FOLLOW_ENTITY
from sbamp_twin.recording.rerun_style import COLOR, RADIUS, SERIES, Z_CENTERLINE


def log_scene(rec: rr.RecordingStream, scene: StaticScene) -> None:
    """Log the static scene and the styles of the columnar entities (static components
    join every row of their entity)."""
    rec.log("map", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    boxes, cyls = obstacle_archetypes(scene.walls, COLOR["wall"], 0.25)
    rec.log("map/walls/boxes", boxes, static=True)
    rec.log("map/walls/cylinders", cyls, static=True)
    line = np.asarray(scene.centerline, dtype=np.float64).reshape(-1, 2)
    if scene.centerline_closed and len(line) > 1:
        line = np.vstack((line, line[:1]))
    rec.log(
        "map/centerline",
        rr.LineStrips3D(
            [xyz(line, Z_CENTERLINE)], radii=RADIUS["centerline"], colors=COLOR["centerline"]
        ),
        static=True,
    )
    car = scene.car
    cx = 0.5 * car.length - car.rear_overhang  # footprint centre ahead of base_link
    rec.log(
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
    rec.log(
        FOLLOW_ENTITY.removeprefix("/"),
        rr.Points3D(FOLLOW_BOX, radii=1e-4, colors=(0, 0, 0, 0)),
        static=True,
    )
    rec.log(
        "map/car/lidar",
        rr.Points3D([[car.lidar_x, 0.0, 0.13]], radii=0.05, colors=(20, 20, 24)),
        static=True,
    )
    for entity, arch in _styles():
        rec.log(entity, arch, static=True)


@functools.cache
def _styles() -> tuple[tuple[str, rr.AsComponents], ...]:
    """The series' and the columnar entities' looks (static components join every row of
    their entity), built once per process: they never change, and an archetype costs
    ~0.1 ms to build, a third of logging it."""
    out: list[tuple[str, rr.AsComponents]] = [
        (entity, rr.SeriesLines(colors=color, names=name, widths=width))
        for entity, (name, color, width) in SERIES.items()
    ]
    points = rr.Points3D.from_fields
    lines = rr.LineStrips3D.from_fields
    out += [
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
    ]
    return tuple(out)


__all__ = ["log_scene"]
