"""Buffered rows of a run as Rerun columns: one ``send_columns`` call per entity and batch.

Rows are numpy arrays whose first two columns are the sim time (s) and the physics step;
positions are placed by ``rerun_convert``'s conventions (map frame, z by ``rerun_style``).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
from numpy.typing import ArrayLike

from sbamp_twin.messages import OccupancyGrid
from sbamp_twin.recording.rerun_convert import (
    equal_strips,
    grid_image_rows,
    quantized,
    quat_z,
    ragged_strips,
    xyz,
)
from sbamp_twin.recording.rerun_style import RADIUS, Z_DS, Z_GRID, Z_MARKER, Z_PATH, Z_POINTS


def send_commands(rec: rr.RecordingStream, a: np.ndarray) -> None:
    times = time_columns(a)
    send_scalars(rec, "series/speed/cmd", a, a[:, 2], times)
    send_scalars(rec, "series/steering/cmd", a, a[:, 3], times)
    send_scalars(rec, "series/lyapunov/V", a, a[:, 4], times)
    seg = a[:, 5:9]
    ok = np.isfinite(seg).all(axis=1)
    if ok.any():
        z = np.full((int(ok.sum()), 2, 1), Z_DS)
        strips = np.concatenate((seg[ok].reshape(-1, 2, 2), z), axis=2)
        cols = rr.LineStrips3D.columns(strips=equal_strips(strips))
        send_rows(rec, "map/ds/segment", a[ok], cols, times if ok.all() else None)
    att = a[:, 9:11]
    ok = np.isfinite(att).all(axis=1)
    if ok.any():
        pos = np.column_stack((att[ok], np.full(int(ok.sum()), Z_POINTS)))
        send_rows(rec, "map/ds/attractor", a[ok], rr.Points3D.columns(positions=pos),
                  times if ok.all() else None)


def send_scans(rec: rr.RecordingStream, rows: np.ndarray,
               ranges: np.ndarray | list[np.ndarray]) -> None:
    """All scans of a batch at once: the hits in ``map`` (what
    ``laser_pose.transform_points(scan.points())`` gives, in float32, rounded to
    ``POSITION_QUANTUM_M``), as beam unit
    vectors rotated by each laser pose; no trigonometry per beam when the scans share
    their beam angles. ``ranges``: (S, B) float32, or one array per scan."""
    lengths = {len(r) for r in ranges}
    if isinstance(ranges, np.ndarray):
        r = ranges
    elif len(lengths) == 1:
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
        # NaN and +-inf fail both comparisons with finite limits: no isfinite pass then
        hit = (r >= rows[:, 7:8]) & (r <= rows[:, 8:9])
        if not np.isfinite(rows[:, 7:9]).all():
            hit &= np.isfinite(r)
    pos = np.empty((int(hit.sum()), 3), dtype=np.float32)
    ux = (cb * ct - sb * st).astype(np.float32)
    # each coordinate rounded while contiguous (a strided (N, 2) view is ~4x slower)
    pos[:, 0] = quantized((rows[:, 2:3].astype(np.float32) + r * ux)[hit])
    uy = (sb * ct + cb * st).astype(np.float32)
    pos[:, 1] = quantized((rows[:, 3:4].astype(np.float32) + r * uy)[hit])
    pos[:, 2] = Z_POINTS
    cols = partitioned(rr.Points3D.from_fields(positions=pos), hit.sum(axis=1))
    send_rows(rec, "map/scan", rows, cols)


# One buffered event: (sim time, step, wall-clock ns, colour, events-table text, marker
# entity, marker label, x, y).
EventRow = tuple[float, int, int, tuple[int, int, int], str, str, str, float, float]


class _Index:
    """A time column as its Arrow array (rerun's ``TimeColumnLike``): sliceable, unlike
    ``rr.TimeColumn``."""

    def __init__(self, name: str, times: pa.Array) -> None:
        self.name, self.times = name, times

    def timeline_name(self) -> str:
        return self.name

    def as_arrow_array(self) -> pa.Array:
        return self.times


def send_events(rec: rr.RecordingStream, events: list[EventRow]) -> None:
    """The events table's rows (one column batch) and each event's own marker entity: what
    ``rec.log`` of a ``TextLog`` and a ``Points3D`` at each event stores, ``log_time`` (the
    wall clock when the event was logged) and ``set_time``'s rounding to ns included."""
    t = np.array([e[0] for e in events], dtype=np.float64)
    idx = [
        _Index("log_time", pa.array(np.array([e[2] for e in events], dtype=np.int64),
                                    pa.timestamp("ns"))),
        _Index("sim_time", pa.array(np.round(1e9 * t).astype(np.int64), pa.duration("ns"))),
        _Index("step", pa.array([e[1] for e in events], pa.int64())),
    ]
    rec.send_columns("events", indexes=idx, columns=rr.TextLog.columns(
        text=[e[4] for e in events], level=["WARN"] * len(events), color=[e[3] for e in events]))
    for i, e in enumerate(events):
        cols = rr.Points3D.columns(positions=[[e[7], e[8], Z_MARKER]], radii=[RADIUS["marker"]],
                                   colors=[e[3]], labels=[e[6]], show_labels=[True])
        rec.send_columns(e[5], indexes=[_Index(x.name, x.times[i : i + 1]) for x in idx],
                         columns=cols)


def send_grids(rec: rr.RecordingStream, grids: list[tuple[float, int, OccupancyGrid]]) -> None:
    idx = np.array([(t, st) for t, st, _ in grids], dtype=np.float64)
    data: list[np.ndarray] | pa.Array
    shapes = {g.data.shape for _, _, g in grids}
    if len(shapes) == 1:  # one contiguous array, handed to Arrow without a copy
        (h, w), = shapes
        cells = np.empty((len(grids), h, w), dtype=np.uint8)
        for i, (_, _, g) in enumerate(grids):
            cells[i] = g.data[::-1].view(np.uint8)  # rows flipped in the one copy
        offsets = np.arange(0, (len(grids) + 1) * h * w, h * w, dtype=np.int32)
        data = pa.ListArray.from_arrays(pa.array(offsets), pa.array(cells.reshape(-1)),
                                        type=rr.components.BlobBatch._ARROW_DATATYPE)
    else:
        data = [grid_image_rows(g).reshape(-1) for _, _, g in grids]
    fmt = [
        rr.components.ImageFormat(
            width=g.width, height=g.height, color_model="L", channel_datatype="U8"
        )
        for _, _, g in grids
    ]
    batches: dict[str, Any] = {  # (from_fields is typed for one grid; it takes batches)
        "data": data,
        "format": fmt,
        "cell_size": [g.resolution for _, _, g in grids],
        "translation": [[g.origin.x, g.origin.y, Z_GRID] for _, _, g in grids],
        "quaternion": [quat_z(g.origin.theta) for _, _, g in grids],
    }
    grid_map = rr.GridMap.from_fields(**batches)
    send_rows(rec, "map/grid", idx, partitioned(grid_map, np.ones(len(grids), np.int32)))


def send_plans(rec: rr.RecordingStream, rows: np.ndarray, paths: np.ndarray,
               trees: np.ndarray, tree_sizes: np.ndarray) -> None:
    """A batch of plans: ``rows`` (n, 6) of sim time, step, has a tree (1/0), path length
    (-1: no path), goal x, y (NaN: no goal); ``paths`` the planar path points of every
    row that has one, in order; ``trees`` (E, 2, 3) the tree strips of every row that has
    one, ``tree_sizes`` their edge counts."""
    with_tree = rows[:, 2] > 0
    if with_tree.any():
        cols = partitioned(rr.LineStrips3D.from_fields(strips=equal_strips(trees)), tree_sizes)
        send_rows(rec, "map/plan/tree", rows[with_tree], cols)
    # a plan without a path clears the drawn path (an empty row); paths and goals are
    # planar (float64) and placed in 3-D here, all of a batch at once
    has_path = rows[:, 3] >= 0
    strips: list[np.ndarray] = []
    if has_path.any():
        points = xyz(paths, Z_PATH)
        strips = np.split(points, np.cumsum(rows[has_path, 3].astype(np.int64))[:-1])
    cols = partitioned(rr.LineStrips3D.from_fields(strips=ragged_strips(strips)),
                       has_path.astype(np.int32))
    times = time_columns(rows)
    send_rows(rec, "map/plan/path", rows, cols, times)
    has_goal = ~np.isnan(rows[:, 4])
    cols = partitioned(rr.Points3D.from_fields(positions=xyz(rows[has_goal, 4:6], Z_POINTS)),
                       has_goal.astype(np.int32))
    send_rows(rec, "map/plan/goal", rows, cols, times)


def time_columns(rows: np.ndarray) -> list[rr.TimeColumn]:
    """The index columns of ``rows``: ``rows[:, 0]`` are sim times, ``rows[:, 1]`` steps
    (built once for the entities that share the rows)."""
    return [
        rr.TimeColumn("sim_time", duration=rows[:, 0]),
        rr.TimeColumn("step", sequence=rows[:, 1].astype(np.int64)),
    ]


def send_rows(rec: rr.RecordingStream, entity: str, rows: np.ndarray,
              columns: Iterable[rr.ComponentColumn],
              times: list[rr.TimeColumn] | None = None) -> None:
    """``rows[:, 0]`` are sim times, ``rows[:, 1]`` steps; ``times``: their
    ``time_columns``, if already built."""
    rec.send_columns(entity, indexes=times or time_columns(rows), columns=columns)


def partitioned(arch: rr.AsComponents, lengths: ArrayLike) -> list[rr.ComponentColumn]:
    """``arch``'s components as columns of rows of ``lengths`` instances each: what
    ``Archetype.columns(...).partition(lengths)`` gives, without the unit-length partition
    that ``columns`` builds first (~1 ms for a batch of scans)."""
    return [batch.partition(lengths) for batch in arch.as_component_batches()]


def send_scalars(
    rec: rr.RecordingStream, entity: str, rows: np.ndarray, values: np.ndarray,
    times: list[rr.TimeColumn] | None = None,
) -> None:
    """``times``: the ``time_columns`` of all of ``rows`` (used when every value is set)."""
    ok = np.isfinite(values)  # NaN means "not defined here" (e.g. no reference)
    if ok.all():
        send_rows(rec, entity, rows, rr.Scalars.columns(scalars=values), times)
    elif ok.any():
        send_rows(rec, entity, rows[ok], rr.Scalars.columns(scalars=values[ok]))


__all__ = [
    "EventRow",
    "partitioned",
    "send_commands",
    "send_events",
    "send_grids",
    "send_plans",
    "send_rows",
    "send_scalars",
    "send_scans",
    "time_columns",
]
