from __future__ import annotations

import math

import numpy as np
import pytest

from sbamp_twin.messages import Odometry, Pose2D
from sbamp_twin.planning.collision_map import CollisionMap
from sbamp_twin.planning.next_waypoint import NextWaypointSelector, WaypointConfig


@pytest.fixture(scope="module")
def loop():
    from sbamp_twin.sim.tracks import load_track, rasterize

    track = load_track("indoor_loop")
    return track, CollisionMap.from_grid(rasterize(track))


def _odom(x, y, theta, t=0.0):
    return Odometry(t, Pose2D(x, y, theta))


def test_goal_wraps_around_the_closed_loop(loop):
    track, cm = loop
    cl = track.centerline
    sel = NextWaypointSelector(cl)
    s_end = cl.length - 0.5
    p = cl.point_at(s_end)
    h = cl.headings()[cl.project(p)[2]]
    wp = sel.select(_odom(p[0], p[1], h), cm)
    s_goal = cl.project(wp.xy)[0]
    assert cl.progress(s_end, s_goal) == pytest.approx(2.0, abs=0.1)
    assert wp.index < 30 and not wp.ambiguous
    assert np.linalg.norm(wp.xy - cl.points[wp.index]) < 0.15


def test_lateral_teleport_recovers_the_nearest_index(loop):
    track, cm = loop
    cl = track.centerline
    sel = NextWaypointSelector(cl)
    s = 0.0
    for _ in range(20):  # drive along the first straight
        p = cl.point_at(s)
        sel.select(_odom(p[0], p[1], 0.0), cm)
        s += 0.3
    p = cl.point_at(s)
    jumped = p + np.array([0.0, 2.5])  # a 2.5 m lateral teleport (to the left)
    wp = sel.select(_odom(jumped[0], jumped[1], 0.0), cm)
    s_true = cl.project(jumped)[0]
    expected = cl.wrap_index(int(np.argmin(np.abs(cl.arc_length - (s_true + 2.0)))))
    assert abs(wp.index - expected) <= 2


def test_goal_skips_points_inside_inflated_obstacles(loop):
    track, _ = loop
    from sbamp_twin.sim.tracks import rasterize

    grid = rasterize(track)
    cl = track.centerline
    data = grid.data.copy()
    goal = cl.point_at(2.0)
    rc = grid.world_to_cell(goal[None])[0]
    data[rc[0] - 4 : rc[0] + 5, rc[1] - 4 : rc[1] + 5] = 100  # a box on the goal
    cm = CollisionMap.from_grid(type(grid)(0.0, grid.resolution, grid.origin, data))
    p = cl.point_at(0.0)
    wp = NextWaypointSelector(cl).select(_odom(p[0], p[1], 0.0), cm)
    assert cm.points_free(wp.xy[None])[0]
    assert np.linalg.norm(wp.xy - goal) < 1.5


def test_large_rotation_is_flagged_ambiguous(loop):
    track, cm = loop
    cl = track.centerline
    sel = NextWaypointSelector(cl)
    p = cl.point_at(3.0)
    assert not sel.select(_odom(p[0], p[1], 0.0), cm).ambiguous
    assert sel.select(_odom(p[0], p[1], math.radians(100)), cm).ambiguous


def test_open_line_clamps_and_bad_pose_keeps_last_goal():
    from sbamp_twin.centerline import Centerline

    xs = np.linspace(0.0, 10.0, 101)
    cl = Centerline(np.column_stack((xs, np.zeros_like(xs))), np.ones(101), np.ones(101), False)
    sel = NextWaypointSelector(cl, WaypointConfig(lookahead_m=2.0))
    wp = sel.select(_odom(9.5, 0.0, 0.0))
    assert wp.index == 100 and wp.x == pytest.approx(10.0)
    nan = sel.select(_odom(np.nan, 0.0, 0.0))
    assert nan.ambiguous and nan.index == 100
    far = sel.select(_odom(5.0, 40.0, 0.0))  # a pose far off the track: nearest stretch
    assert far.index == 70
