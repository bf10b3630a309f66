"""The layout (blueprint) stored in every ``recording.rrd``: what a person sees on opening it.

Left: the map, seen from straight above with x right and y up (REP 103), in two tabs:
one follows the car at a scale where the car, its scan and its tree are legible, the other
frames the whole track. The map is a ``Spatial3DView`` of z = 0 primitives rather than a
``Spatial2DView``: Rerun's 2-D views are image-like (y down) and would mirror the track.
Right: one plot per unit (speed, steering, V(xi), planner latency, tree size, clearance,
path cost), each over the whole run on the ``sim_time`` timeline, no legend over the data
(single-series plots need none, the others name their colours in the title), and the
events table.
"""

from __future__ import annotations

from typing import Literal

import rerun.blueprint as rrb

from sbamp_twin.recording.base import StaticScene

# The follow tab tracks this entity (a child of the car); Rerun places the camera at 1.5x
# the radius of its bounding box, so its two invisible corners (car frame, m) set the scale:
# from 3 m behind the car to 9 m ahead (what the planner looks at), 6 m across; the car is
# then ~40 px long in a 900 px wide view.
FOLLOW_ENTITY = "/map/car/follow_frame"
FOLLOW_BOX = [[-3.0, -3.0, 0.0], [9.0, 3.0, 0.0]]
FOLLOW_HEIGHT_M = 10.0

# Plots: (title, origin, contents or None for "$origin/**"). Legends are off (they cover
# data in a corner): a plot of several series names their colours in its title.
PLOTS: list[tuple[str, str, list[str] | None]] = [
    ("Speed (m/s): cmd orange, actual blue (thick), odometry green", "/series/speed", None),
    ("Steering angle (rad): cmd orange, actual blue (thick)", "/series/steering", None),
    ("Lyapunov V(xi) (m^2)", "/series/lyapunov", None),
    ("Planner latency (ms)", "/series/planner/latency_ms", None),
    ("RRT* tree size (nodes)", "/series/planner/tree_size", None),
    ("Clearance to walls (m)", "/series/scalars/clearance_m", None),
    ("Path cost (m)", "/series/planner/cost", None),
    ("Other scalars (legend on)", "/series",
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


def _whole_run() -> rrb.VisibleTimeRange:
    return rrb.VisibleTimeRange(
        "sim_time", start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
    )


def _map_view(name: str, eye_controls: rrb.EyeControls3D | None) -> rrb.Spatial3DView:
    return rrb.Spatial3DView(
        name=name,
        eye_controls=eye_controls,
        origin="/map",
        background=rrb.Background(kind="SolidColor", color=(250, 250, 252)),
        line_grid=rrb.LineGrid3D(visible=False),
    )


def default_blueprint(
    scene: StaticScene | None = None,
    *,
    start: tuple[float, float] = (0.0, 0.0),
    track_car: bool = True,
    play_state: Literal["paused", "playing", "following"] = "paused",
) -> rrb.Blueprint:
    """The stored layout. ``start`` is where the follow camera starts (it then tracks the
    car unless ``track_car`` is off); ``play_state`` is the time panel's ("paused",
    "playing", "following": the cursor at the latest data)."""
    follow = _map_view("Map: following the car", _follow_eye(start, track_car))
    track = _map_view("Map: whole track",
                      _whole_track_eye(scene) if scene is not None else None)
    plots = {
        title: rrb.TimeSeriesView(
            name=title,
            origin=origin,
            contents=contents if contents is not None else "$origin/**",
            plot_legend=rrb.PlotLegend(corner="LeftTop", visible=title.startswith("Other")),
            time_ranges=_whole_run(),
        )
        for title, origin, contents in PLOTS
    }
    events = rrb.TextLogView(name="Events", origin="/events")
    right = rrb.Vertical(
        plots[PLOTS[0][0]],
        plots[PLOTS[1][0]],
        plots["Lyapunov V(xi) (m^2)"],
        rrb.Horizontal(plots["Planner latency (ms)"], plots["RRT* tree size (nodes)"]),
        rrb.Horizontal(plots["Clearance to walls (m)"], plots["Path cost (m)"]),
        rrb.Tabs(events, plots[PLOTS[-1][0]], active_tab=0),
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
]
