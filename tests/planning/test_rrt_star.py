from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sbamp_twin.messages import Pose2D
from sbamp_twin.planning.collision_map import CollisionMap
from sbamp_twin.planning.rrt_star import RRTStar, RRTStarConfig
from tests.planning.conftest import box_grid


def _edge_free_fine(cm: CollisionMap, a: np.ndarray, b: np.ndarray) -> bool:
    """Independent check: points every res/10 along the edge, each looked up in the grid."""
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / (cm.resolution / 10))) + 1)
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    col = np.floor((pts[:, 0] - cm.origin.x) / cm.resolution).astype(int)
    row = np.floor((pts[:, 1] - cm.origin.y) / cm.resolution).astype(int)
    h, w = cm.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    return bool(inside.all() and (cm.blocked[row, col] == 0).all())


def _assert_valid_path(res, cm, start, goal, tol):
    pts = res.path.points
    assert np.allclose(pts[0], start)
    assert np.linalg.norm(pts[-1] - goal) <= tol + 1e-9
    for a, b in itertools.pairwise(pts):
        assert _edge_free_fine(cm, a, b), (a, b)
    assert math.isclose(res.cost, res.path.length())


WALLS = box_grid(12.0, 4.0, boxes=[(4.0, 0.0, 4.5, 2.8), (8.0, 1.2, 8.5, 4.0)])


def test_every_edge_of_returned_paths_is_free_at_finer_resolution():
    cm = CollisionMap.from_grid(WALLS)
    planner = RRTStar(RRTStarConfig(max_iterations=400), rng=np.random.default_rng(1))
    start, goal = np.array([1.0, 1.0]), np.array([11.0, 3.0])
    solved = 0
    for _ in range(6):
        res = planner.plan(Pose2D(*start, 0.0), goal, cm, 0.0)
        if res.solved:
            solved += 1
            _assert_valid_path(res, cm, start, goal, planner.config.goal_tolerance)
    assert solved >= 3
    assert res.tree_edges.shape == (res.tree_size - 1, 2, 2)


def test_path_cost_never_increases_over_cycles_for_a_fixed_seed():
    cm = CollisionMap.from_grid(WALLS)
    planner = RRTStar(RRTStarConfig(max_iterations=200), rng=np.random.default_rng(7))
    costs = [planner.plan(Pose2D(1.0, 1.0, 0.0), np.array([11.0, 3.0]), cm, 0.0).cost
             for _ in range(10)]
    assert np.isfinite(costs[-1])
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(costs))


def test_more_iterations_never_cost_more_from_scratch():
    cm = CollisionMap.from_grid(WALLS)
    costs = []
    for budget in (400, 800, 1600):
        cfg = RRTStarConfig(max_iterations=budget, shortcut=False)
        res = RRTStar(cfg, rng=np.random.default_rng(3)).plan(
            Pose2D(1.0, 1.0, 0.0), np.array([11.0, 3.0]), cm, 0.0)
        costs.append(res.cost)
        assert res.iterations == budget
    assert np.isfinite(costs[-1])
    assert costs[0] >= costs[1] >= costs[2]


def test_same_seed_gives_the_same_plan():
    cm = CollisionMap.from_grid(WALLS)
    out = []
    for _ in range(2):
        p = RRTStar(RRTStarConfig(max_iterations=500), rng=np.random.default_rng(11))
        out.append(p.plan(Pose2D(1.0, 1.0, 0.0), np.array([11.0, 3.0]), cm, 0.0))
    assert out[0].status == out[1].status and out[0].tree_size == out[1].tree_size
    assert np.array_equal(out[0].path.points, out[1].path.points)


def test_walled_in_goal_gives_no_path_not_an_exception():
    grid = box_grid(8.0, 4.0, boxes=[(5.0, 1.0, 7.0, 1.2), (5.0, 2.8, 7.0, 3.0),
                                     (5.0, 1.0, 5.2, 3.0), (6.8, 1.0, 7.0, 3.0)])
    cm = CollisionMap.from_grid(grid)
    res = RRTStar(RRTStarConfig(max_iterations=600), rng=np.random.default_rng(0)).plan(
        Pose2D(1.0, 2.0, 0.0), np.array([6.0, 2.0]), cm, 1.5)
    assert res.status == "no_path" and res.path is None and res.iterations == 600
    assert res.stamp == 1.5 and math.isinf(res.cost)


def test_bad_inputs_give_defined_statuses():
    cm = CollisionMap.from_grid(WALLS)
    p = RRTStar(RRTStarConfig(max_iterations=50), rng=np.random.default_rng(0))
    start = Pose2D(1.0, 1.0, 0.0)
    assert p.plan(start, np.array([50.0, 1.0]), cm, 0.0).status == "goal_off_map"
    assert p.plan(start, np.array([np.nan, 1.0]), cm, 0.0).status == "goal_off_map"
    assert p.plan(start, np.array([1.0]), cm, 0.0).status == "goal_off_map"
    assert p.plan(Pose2D(-3.0, 1.0, 0.0), np.array([2.0, 1.0]), cm, 0.0).status == "start_off_map"
    assert p.plan(Pose2D(np.inf, 1.0, 0.0), np.array([2.0, 1.0]), cm, 0.0).status == \
        "start_off_map"
    assert p.plan(start, np.array([4.25, 1.0]), cm, 0.0).status == "goal_in_collision"


def test_start_inside_inflation_escapes_to_the_nearest_free_cell():
    cm = CollisionMap.from_grid(WALLS)
    start = np.array([3.85, 1.0])  # 0.15 m from the wall: inside the 0.255 m inflation
    assert not cm.points_free(start[None])[0]
    res = RRTStar(RRTStarConfig(max_iterations=800), rng=np.random.default_rng(2)).plan(
        Pose2D(*start, 0.0), np.array([2.0, 3.0]), cm, 0.0)
    assert res.status == "start_in_collision" and res.solved
    assert np.allclose(res.path.points[0], start)
    assert cm.points_free(res.path.points[1:]).all()
    for a, b in zip(res.path.points[1:-1], res.path.points[2:], strict=True):
        assert _edge_free_fine(cm, a, b)


def test_tree_is_reused_rerooted_and_pruned_when_the_map_changes():
    cm = CollisionMap.from_grid(WALLS)
    p = RRTStar(RRTStarConfig(max_iterations=800), rng=np.random.default_rng(5))
    goal = np.array([11.0, 3.0])
    first = p.plan(Pose2D(1.0, 1.0, 0.0), goal, cm, 0.0)
    assert first.solved
    moved = p.plan(Pose2D(1.5, 1.2, 0.0), goal, cm, 0.1)
    assert moved.solved and np.allclose(moved.path.points[0], [1.5, 1.2])
    assert moved.tree_size > first.tree_size  # kept, not rebuilt
    blocked = CollisionMap.from_grid(box_grid(
        12.0, 4.0, boxes=[(4.0, 0.0, 4.5, 2.8), (8.0, 1.2, 8.5, 4.0), (6.0, 1.5, 6.5, 4.0)]))
    res = p.plan(Pose2D(1.5, 1.2, 0.0), goal, blocked, 0.2)
    edges = res.tree_edges
    assert all(_edge_free_fine(blocked, a, b) for a, b in edges)
    if res.solved:
        _assert_valid_path(res, blocked, np.array([1.5, 1.2]), goal, p.config.goal_tolerance)


@pytest.mark.slow
def test_finds_its_way_around_a_corner_of_indoor_loop():
    from sbamp_twin.sim.tracks import load_track, rasterize

    track = load_track("indoor_loop")
    cm = CollisionMap.from_grid(rasterize(track))
    cl = track.centerline
    corner = int(np.argmax(np.abs(np.diff(np.unwrap(cl.headings()))) > 0.05))
    s0 = cl.arc_length[max(corner - 25, 0)]
    start, goal = cl.point_at(s0), cl.point_at(s0 + 5.0)
    assert not cm.segment_free(start, goal)  # the straight line cuts the corner
    p = RRTStar(RRTStarConfig(max_iterations=600), rng=np.random.default_rng(0))
    res = p.plan(Pose2D(*start, 0.0), goal, cm, 0.0)
    for _ in range(4):
        if res.solved:
            break
        res = p.plan(Pose2D(*start, 0.0), goal, cm, 0.0)
    assert res.solved
    _assert_valid_path(res, cm, start, goal, p.config.goal_tolerance)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    boxes=st.lists(st.tuples(st.floats(0.5, 5.0), st.floats(0.5, 3.0), st.floats(0.1, 1.5),
                             st.floats(0.1, 1.5)), max_size=5),
    start=st.tuples(st.floats(0.0, 6.0), st.floats(0.0, 4.0)),
    goal=st.tuples(st.floats(-0.5, 6.5), st.floats(-0.5, 4.5)),
    seed=st.integers(0, 2**16),
)
def test_random_worlds_give_valid_paths_or_defined_statuses(boxes, start, goal, seed):
    grid = box_grid(6.0, 4.0, boxes=[(x, y, x + w, y + h) for x, y, w, h in boxes])
    cm = CollisionMap.from_grid(grid)
    p = RRTStar(RRTStarConfig(max_iterations=150), rng=np.random.default_rng(seed))
    res = p.plan(Pose2D(start[0], start[1], 0.0), np.array(goal), cm, 0.0)
    assert res.status in {"solved", "no_path", "start_in_collision", "goal_in_collision",
                          "goal_off_map", "start_off_map"}
    if res.solved:
        pts = res.path.points
        assert np.allclose(pts[0], start)
        first = 1 if res.status == "start_in_collision" else 0
        for a, b in zip(pts[first:-1], pts[first + 1 :], strict=True):
            assert _edge_free_fine(cm, a, b)
        assert np.linalg.norm(pts[-1] - np.array(goal)) <= p.config.goal_tolerance + 1e-9
    else:
        assert math.isinf(res.cost)


def _scan_nearest(xy, sx, sy):
    """The linear scan the bucket index replaces: strict <, so the lowest index on ties."""
    best, d_best = 0, math.inf
    for i in range(xy.shape[0]):
        d = (xy[i, 0] - sx) ** 2 + (xy[i, 1] - sy) ** 2
        if d < d_best:
            best, d_best = i, d
    return best, d_best


@pytest.mark.parametrize("seed", range(4))
def test_neighbor_grid_answers_exactly_what_a_linear_scan_does(seed):
    from sbamp_twin.planning.neighbor_grid import (
        grid_build,
        grid_insert,
        grid_nearest,
        grid_within,
    )

    rng = np.random.default_rng(seed)
    n0, n = 40, 400
    # Points snapped to a 0.25 m lattice: many exact ties and points on cell borders.
    xy = np.round(rng.uniform(-1.0, 6.0, (n, 2)) * 4.0) / 4.0
    cell = [0.5, 0.25, 0.3, 2.0][seed]
    nxt = np.empty(n, dtype=np.int64)
    head, meta = grid_build(xy, n0, 0.0, 0.0, 5.0, 5.0, cell, np.empty(0, dtype=np.int64), nxt)
    near = np.empty(n, dtype=np.int64)
    for k in range(n0, n):
        q = np.round(rng.uniform(-3.0, 8.0, 2) * 4.0) / 4.0 + rng.choice([0.0, 0.01])
        i, d = grid_nearest(meta, head, nxt, xy, k, q[0], q[1])
        assert (i, d) == _scan_nearest(xy[:k], q[0], q[1])
        radius = float(rng.choice([0.25, 0.5, 0.37, 1.5]))
        m = grid_within(meta, head, nxt, xy, k, q[0], q[1], radius, i, near)
        d2 = ((xy[:k] - q) ** 2).sum(axis=1)
        want = [j for j in range(k)
                if (xy[j, 0] - q[0]) ** 2 + (xy[j, 1] - q[1]) ** 2 <= radius * radius or j == i]
        assert near[:m].tolist() == want, (d2[want], radius)
        grid_insert(meta, head, nxt, xy, k)
