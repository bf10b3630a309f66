from __future__ import annotations

import math

import numpy as np
import pytest

from sbamp_twin.messages import Pose2D, Scan
from sbamp_twin.planning.collision_map import CollisionMap
from sbamp_twin.planning.occupancy_grid import GridConfig, OccupancyGridMapper
from tests.planning.conftest import box_grid, corridor_scan

BOUNDS = (-2.0, -3.0, 12.0, 3.0)


def _cell_centres_y(mapper: OccupancyGridMapper, col: int) -> np.ndarray:
    rows = np.nonzero(mapper.occupied()[:, col])[0]
    return mapper.origin.y + (rows + 0.5) * mapper.config.resolution


def test_known_walls_are_marked_within_one_cell():
    m = OccupancyGridMapper(bounds=BOUNDS)
    for x in (0.0, 0.5, 1.0):
        m.update(corridor_scan(Pose2D(x, 0.0, 0.0)), Pose2D(x, 0.0, 0.0))
    res = m.config.resolution
    for x in (0.5, 1.0, 2.0, 3.0):  # hits farther apart than a cell beyond ~3 m
        col = int((x - BOUNDS[0]) / res)
        ys = _cell_centres_y(m, col)
        assert ys.size >= 2, f"no wall cells at x={x}"
        assert np.all(np.min(np.abs(np.abs(ys)[:, None] - 1.0), axis=1) <= res), ys
        assert np.any(np.abs(ys - 1.0) <= res) and np.any(np.abs(ys + 1.0) <= res)
    # Nothing between the walls is occupied.
    inner = m.occupied()[int((-0.9 - BOUNDS[1]) / res) : int((0.9 - BOUNDS[1]) / res)]
    assert not inner.any()


def test_removed_obstacle_clears_within_five_scans():
    m = OccupancyGridMapper(bounds=BOUNDS)
    pose = Pose2D(0.0, 0.0, 0.0)
    box = (3.0, -0.3, 3.4, 0.3)
    for _ in range(5):
        m.update(corridor_scan(pose, box=box), pose)
    cm = m.collision_map()
    assert not cm.points_free(np.array([[3.0, 0.0]]))[0]
    cleared_after = None
    for k in range(1, 6):
        m.update(corridor_scan(pose), pose)
        occ = m.occupied()
        res = m.config.resolution
        r0, r1 = int((-0.3 - BOUNDS[1]) / res), int((0.3 - BOUNDS[1]) / res)
        c0, c1 = int((2.9 - BOUNDS[0]) / res), int((3.5 - BOUNDS[0]) / res)
        if not occ[r0:r1, c0:c1].any():
            cleared_after = k
            break
    assert cleared_after is not None and cleared_after <= 5
    assert m.collision_map().points_free(np.array([[3.0, 0.0]]))[0]


def test_bad_scans_and_poses_leave_the_grid_defined():
    m = OccupancyGridMapper(bounds=BOUNDS)
    empty = Scan(0.0, 0.0, 0.01, 0.05, 25.0, np.zeros(0, dtype=np.float32))
    assert m.update(empty, Pose2D(0, 0, 0)) == 0
    bad = np.array([np.nan, -np.inf, np.nan, 0.01], dtype=np.float32)
    assert m.update(Scan(0.0, -0.1, 0.05, 0.05, 25.0, bad), Pose2D(0, 0, 0)) == 0
    assert m.update(corridor_scan(Pose2D(0, 0, 0)), Pose2D(np.nan, 0, 0)) == 0
    assert (m.message(0.0).data == -1).all()
    # A laser far off the map: beams that cross the map are still fused, none crash.
    m.update(corridor_scan(Pose2D(-30.0, 0.0, 0.0)), Pose2D(-30.0, 0.0, 0.0))
    m.update(corridor_scan(Pose2D(100.0, 50.0, 1.0)), Pose2D(100.0, 50.0, 1.0))
    msg = m.message(1.0)
    assert msg.data.dtype == np.int8 and msg.data.min() >= -1 and msg.data.max() <= 100


def test_message_has_ros_semantics_and_unknown_is_minus_one():
    m = OccupancyGridMapper(bounds=BOUNDS)
    m.update(corridor_scan(Pose2D(0, 0, 0)), Pose2D(0, 0, 0))
    msg = m.message(3.0)
    assert msg.stamp == 3.0 and msg.resolution == 0.05
    assert msg.world_to_cell(np.array([[0.5, 0.0]]))[0].tolist() == [60, 50]
    assert msg.data[60, 50] < 50 and msg.data[60, 50] >= 0
    assert msg.data[0, 0] == -1  # behind the laser, never seen
    wall = msg.world_to_cell(np.array([[2.0, 1.0]]))[0]
    assert msg.data[wall[0], wall[1]] > 50 or msg.data[wall[0] - 1, wall[1]] > 50


def test_rolling_window_recentres_and_keeps_walls():
    m = OccupancyGridMapper(GridConfig(rolling_window_m=8.0))
    for x in np.arange(0.0, 12.0, 0.5):
        m.update(corridor_scan(Pose2D(x, 0.0, 0.0)), Pose2D(x, 0.0, 0.0))
    cm = m.collision_map()
    xmin, _, xmax, _ = cm.bounds
    assert xmin < 11.5 < xmax and xmax - xmin == 8.0
    assert not cm.points_free(np.array([[11.0, 1.0]]))[0]
    assert cm.points_free(np.array([[11.0, 0.0]]))[0]


def test_a_track_too_large_for_one_grid_gets_a_rolling_window():
    big = (-100.0, -100.0, 100.0, 100.0)  # 16 million cells at 5 cm
    cfg = GridConfig(rolling_window_m=8.0, max_track_cells=1_000_000)
    m = OccupancyGridMapper(cfg, bounds=big)
    whole = OccupancyGridMapper(GridConfig(max_track_cells=10**9), bounds=(-2.0, -3.0, 2.0, 3.0))
    assert whole.shape == (120, 80)  # under the limit: the whole track, as before
    for x in np.arange(40.0, 52.0, 0.5):
        m.update(corridor_scan(Pose2D(x, 0.0, 0.0)), Pose2D(x, 0.0, 0.0))
    cm = m.collision_map()
    xmin, _, xmax, _ = cm.bounds
    assert m.shape == (160, 160) and xmin < 51.5 < xmax and xmax - xmin == 8.0
    assert not cm.points_free(np.array([[51.0, 1.0]]))[0]  # the wall beside the car
    assert cm.points_free(np.array([[51.0, 0.0]]))[0]


def test_prior_map_is_used_and_updated_by_scans():
    prior = box_grid(10.0, 4.0, boxes=[(4.0, 1.8, 4.4, 2.2)], border=False)
    m = OccupancyGridMapper(prior=prior)
    assert m.shape == prior.data.shape
    assert not m.collision_map().points_free(np.array([[4.2, 2.0]]))[0]
    pose = Pose2D(1.0, 2.0, 0.0)
    for _ in range(5):
        m.update(corridor_scan(pose, y_walls=(0.5, 3.5)), pose)
    assert m.collision_map().points_free(np.array([[4.2, 2.0]]))[0]


def test_collision_map_queries_match_the_inflated_grid():
    grid = box_grid(6.0, 4.0, boxes=[(2.0, 0.0, 2.5, 3.0)])
    cm = CollisionMap.from_grid(grid)
    r = GridConfig().inflation_radius
    assert cm.points_free(np.array([[2.0 - r - 0.06, 1.0]]))[0]  # just outside the band
    assert not cm.points_free(np.array([[1.9, 1.0]]))[0]  # inside the inflation band
    assert cm.points_free(np.array([[1.5, 1.0]]))[0]
    assert not cm.segment_free(np.array([1.0, 1.0]), np.array([4.0, 1.0]))
    assert cm.segment_free(np.array([1.0, 3.8]), np.array([4.0, 3.8])) is False  # border
    assert cm.segment_free(np.array([1.0, 3.4]), np.array([4.0, 3.4]))
    out = cm.segments_free(np.array([[1.0, 1.0], [1.0, 3.4]]), np.array([[4.0, 1.0], [4.0, 3.4]]))
    assert out.tolist() == [False, True]
    assert cm.points_free(np.array([[-1.0, 1.0], [np.nan, 1.0]])).tolist() == [False, False]
    c = cm.clearance(np.array([[1.8, 2.025], [np.nan, 0.0]]))
    assert abs(c[0] - (2.025 - 1.8)) < 1e-9 and np.isnan(c[1])


def test_each_cell_gets_one_update_per_scan_and_hits_beat_misses():
    m = OccupancyGridMapper(bounds=BOUNDS)
    cfg = m.config
    m.update(corridor_scan(Pose2D(0.0, 0.0, 0.3)), Pose2D(0.0, 0.0, 0.3))
    values = set(np.unique(m._logodds).tolist())
    allowed = {0.0, float(np.float32(cfg.l_miss)), float(np.float32(cfg.l_hit))}
    assert values == allowed, values  # a second update of any cell would give another value


def test_far_return_marks_its_end_but_carves_only_the_carve_range():
    cfg = GridConfig(max_carve_range_m=4.0)
    m = OccupancyGridMapper(cfg, bounds=(-1.0, -1.0, 11.0, 1.0))
    ranges = np.array([8.0], dtype=np.float32)
    m.update(Scan(0.0, 0.0, 0.01, 0.05, 25.0, ranges), Pose2D(0.0, 0.0, 0.0))
    msg = m.message(0.0)
    cells = msg.world_to_cell(np.array([[2.0, 0.0], [6.0, 0.0], [8.0, 0.0]]))
    near, beyond, end = (msg.data[r, c] for r, c in cells)
    assert 0 <= near < 50  # carved
    assert beyond == -1  # past the carve range: never seen
    assert end > 50  # the return itself is still marked


def test_collision_snapshot_is_kept_until_a_cell_flips():
    m = OccupancyGridMapper(bounds=BOUNDS)
    pose = Pose2D(0.0, 0.0, 0.0)
    for _ in range(3):
        m.update(corridor_scan(pose), pose)
    first = m.collision_map()
    m.update(corridor_scan(pose), pose)
    assert m.collision_map() is first  # same scene: nothing flipped
    m.update(corridor_scan(pose, box=(3.0, -0.3, 3.4, 0.3)), pose)
    second = m.collision_map()
    assert second is not first and not second.points_free(np.array([[3.0, 0.0]]))[0]


@pytest.mark.parametrize("field,value", [("angle_increment", math.nan),
                                         ("range_max", math.nan), ("angle_min", math.inf),
                                         ("range_min", math.nan), ("stamp", math.nan)])
def test_a_scan_with_a_broken_header_leaves_the_grid_unchanged(field: str, value: float) -> None:
    # A NaN angle or range limit once sent the traversal outside the grid (a segfault).
    from dataclasses import replace

    mapper = OccupancyGridMapper(GridConfig(), bounds=(-3.0, -3.0, 3.0, 3.0))
    scan = replace(corridor_scan(Pose2D(0.0, 0.0, 0.0)), **{field: value})
    assert mapper.update(scan, Pose2D(0.0, 0.0, 0.0)) == 0
    assert not mapper.occupied().any()


def test_hits_under_the_car_are_cleared_and_only_those():
    """Scans fused at a wrong pose (a localisation jump) leave hits beside and behind the
    laser, where no beam passes to clear them; the car's own footprint is known free."""
    m = OccupancyGridMapper(bounds=BOUNDS)
    wrong, right = Pose2D(0.0, 0.9, 0.0), Pose2D(0.0, 0.0, 0.0)
    for _ in range(3):  # the true walls y = +-1 seen from the right pose, fused 0.9 m off
        m.update(corridor_scan(right), wrong)
    car = dict(rear=0.12, front=0.46, half_width=0.155)
    res = m.config.resolution
    cells = np.argwhere(m.occupied())
    xy = np.column_stack((m.origin.x + (cells[:, 1] + 0.5) * res,
                          m.origin.y + (cells[:, 0] + 0.5) * res))
    under = ((xy[:, 0] >= -car["rear"]) & (xy[:, 0] <= car["front"])
             & (np.abs(xy[:, 1]) <= car["half_width"]))
    assert under.any()  # the wall y = -1 fused 0.9 m up runs under the car
    before = m.collision_map()
    assert m.clear_footprint(right, **car) == int(under.sum())
    occ = m.occupied()
    assert not occ[cells[under, 0], cells[under, 1]].any()
    assert occ[cells[~under, 0], cells[~under, 1]].all()  # the rest stays, walls included
    # The inflated view is updated incrementally like a scan's flips: it matches a recount.
    counts = m._infl.copy()
    m._recount()
    np.testing.assert_array_equal(counts, m._infl)
    assert m.collision_map() is not before
    assert m.clear_footprint(right, **car) == 0  # nothing left to clear
    assert m.clear_footprint(Pose2D(math.nan, 0.0, 0.0), **car) == 0
