"""The layout (blueprint) stored in every ``recording.rrd``: what a person sees on opening it.

Left: the map, seen from straight above with x right and y up (REP 103), in two tabs:
one follows the car at a scale where the car, its scan and its tree are legible, the other
frames the whole track. The map is a ``Spatial3DView`` of z = 0 primitives rather than a
``Spatial2DView``: Rerun's 2-D views are image-like (y down) and would mirror the track.
Right: one plot per unit (speed, steering, V(xi), planner latency, tree size, clearance,
path cost), each over the whole run on the ``sim_time`` timeline, legends in a corner kept
free of data by a y range with headroom, and the events table.
"""

from __future__ import annotations

import math

import rerun.blueprint as rrb

from sbamp_twin.recording.base import StaticScene

# The follow tab tracks this entity (a child of the car); Rerun places the camera at 1.5x
# the radius of its bounding box, so its two invisible corners (car frame, m) set the scale:
# from 2 m behind the car to 5 m ahead, 5 m across.
FOLLOW_ENTITY = "/map/car/follow_frame"
FOLLOW_BOX = [[-2.0, -2.5, 0.0], [5.0, 2.5, 0.0]]
FOLLOW_HEIGHT_M = 6.5
# Fraction of a plot's height kept above the data for the legend.
LEGEND_HEADROOM = 0.45

# Plots: (title, origin, contents or None for "$origin/**").
PLOTS: list[tuple[str, str, list[str] | None]] = [
    ("Speed (m/s)", "/series/speed", None),
    ("Steering angle (rad)", "/series/steering", None),
    ("Lyapunov V(xi) (m^2)", "/series/lyapunov", None),
    ("Planner latency (ms)", "/series/planner/latency_ms", None),
    ("RRT* tree size (nodes)", "/series/planner/tree_size", None),
    ("Clearance to walls (m)", "/series/scalars/clearance_m", None),
    ("Path cost (m)", "/series/planner/cost", None),
    ("Other scalars", "/series",
     ["/series/scalars/**", "- /series/scalars/clearance_m", "/series/planner/solved",
      "/series/planner/iterations"]),
]


def _whole_track_eye(scene: StaticScene) -> rrb.EyeControls3D:
    xmin, ymin, xmax, ymax = scene.bounds
    cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
    span = max(xmax - xmin, ymax - ymin, 1.0)
    return rrb.EyeControls3D(
        position=[cx, cy - 1e-3 * span, 1.1 * span],  # straight down, y up on screen
        look_target=[cx, cy, 0.0],
        eye_up=[0.0, 1.0, 0.0],
    )


def _follow_eye(start: tuple[float, float], track: bool) -> rrb.EyeControls3D:
    x, y = start
    return rrb.EyeControls3D(
        position=[x, y - 1e-3, FOLLOW_HEIGHT_M],
        look_target=[x, y, 0.0],
        eye_up=[0.0, 1.0, 0.0],
        tracking_entity=FOLLOW_ENTITY if track else None,
    )


def _y_axis(series_range: tuple[float, float] | None) -> rrb.ScalarAxis | None:
    """A y range with room above the data for the legend (None: Rerun's auto range)."""
    if series_range is None:
        return None
    lo, hi = series_range
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    span = max(hi - lo, 1e-3 * max(abs(hi), 1.0), 1e-6)
    return rrb.ScalarAxis(range=(lo - 0.05 * span, hi + LEGEND_HEADROOM * span / 0.55))


def plot_range(
    origin: str, contents: list[str] | None, series: dict[str, tuple[float, float]]
) -> tuple[float, float] | None:
    """(min, max) over the series a plot shows, from per-entity ranges (None if none)."""
    if contents is None:
        keep = [r for e, r in series.items() if e == origin or e.startswith(origin + "/")]
    elif any("*" in c or c.startswith("-") for c in contents):
        return None  # a catch-all plot: leave it to Rerun
    else:
        keep = [series[e] for e in contents if e in series]
    if not keep:
        return None
    return min(lo for lo, _ in keep), max(hi for _, hi in keep)


def _whole_run() -> rrb.VisibleTimeRange:
    return rrb.VisibleTimeRange(
        "sim_time", start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
    )


def default_blueprint(
    scene: StaticScene | None = None,
    *,
    start: tuple[float, float] = (0.0, 0.0),
    series_ranges: dict[str, tuple[float, float]] | None = None,
    track_car: bool = True,
    play_state: str = "paused",
) -> rrb.Blueprint:
    """The stored layout. ``start`` is where the follow camera starts (it then tracks the
    car unless ``track_car`` is off); ``series_ranges`` maps a series entity (leading
    ``/``) to its data's (min, max), known at the end of a run, so each legend can sit
    above its data; ``play_state`` is the time panel's ("paused", "playing", "following":
    the cursor at the latest data)."""
    series_ranges = series_ranges or {}
    map_kwargs = {
        "origin": "/map",
        "background": rrb.Background(kind="SolidColor", color=(250, 250, 252)),
        "line_grid": rrb.LineGrid3D(visible=False),
    }
    follow = rrb.Spatial3DView(
        name="Map: following the car", eye_controls=_follow_eye(start, track_car), **map_kwargs
    )
    track = rrb.Spatial3DView(
        name="Map: whole track",
        eye_controls=_whole_track_eye(scene) if scene is not None else None,
        **map_kwargs,
    )
    plots = {
        title: rrb.TimeSeriesView(
            name=title,
            origin=origin,
            contents=contents if contents is not None else "$origin/**",
            plot_legend=rrb.PlotLegend(corner="RightTop"),
            axis_y=_y_axis(plot_range(origin, contents, series_ranges)),
            time_ranges=_whole_run(),
        )
        for title, origin, contents in PLOTS
    }
    events = rrb.TextLogView(name="Events", origin="/events")
    right = rrb.Vertical(
        plots["Speed (m/s)"],
        plots["Steering angle (rad)"],
        plots["Lyapunov V(xi) (m^2)"],
        rrb.Horizontal(plots["Planner latency (ms)"], plots["RRT* tree size (nodes)"]),
        rrb.Horizontal(plots["Clearance to walls (m)"], plots["Path cost (m)"]),
        rrb.Tabs(events, plots["Other scalars"], active_tab=0),
        row_shares=[1.0, 1.0, 1.0, 1.0, 1.0, 1.2],
    )
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Tabs(follow, track, active_tab=0), right, column_shares=[3, 2]),
        rrb.TimePanel(timeline="sim_time", play_state=play_state, state="collapsed"),
        collapse_panels=True,
    )


__all__ = [
    "FOLLOW_BOX",
    "FOLLOW_ENTITY",
    "FOLLOW_HEIGHT_M",
    "PLOTS",
    "default_blueprint",
    "plot_range",
]
