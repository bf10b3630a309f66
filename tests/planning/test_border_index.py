"""The tiled border index gives the KD-tree's distances bit for bit."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sbamp_twin.messages import Pose2D
from sbamp_twin.planning.collision_map import CollisionMap, _border


def _reference(occ: np.ndarray, res: float, o: Pose2D, q: np.ndarray) -> np.ndarray:
    """The former implementation: a cKDTree over border centres plus the own-cell check."""
    rows, cols = np.nonzero(_border(occ))
    tree = cKDTree(np.column_stack((o.x + (cols + 0.5) * res, o.y + (rows + 0.5) * res)))
    out = np.full(len(q), np.nan)
    fin = np.isfinite(q).all(axis=1)
    qq = q[fin]
    d, _ = tree.query(qq)
    r = np.floor((qq[:, 1] - o.y) / res).astype(np.int64)
    c = np.floor((qq[:, 0] - o.x) / res).astype(np.int64)
    h, w = occ.shape
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    own = np.zeros(len(qq), dtype=bool)
    own[inside] = occ[r[inside], c[inside]]
    cx, cy = o.x + (c[own] + 0.5) * res, o.y + (r[own] + 0.5) * res
    d[own] = np.minimum(d[own], np.hypot(qq[own, 0] - cx, qq[own, 1] - cy))
    out[fin] = d
    return out


def _random_map(rng: np.random.Generator) -> tuple[np.ndarray, float, Pose2D]:
    h, w = (int(v) for v in rng.integers(3, 200, 2))
    occ = np.zeros((h, w), dtype=bool)
    for _ in range(int(rng.integers(1, 10))):
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        occ[r : r + int(rng.integers(1, 25)), c : c + int(rng.integers(1, 25))] = True
    res = float(rng.choice([0.05, 0.1, 0.037]))
    return occ, res, Pose2D(float(rng.normal() * 3), float(rng.normal() * 3), 0.0)


def test_clearance_equals_the_kd_tree_distances_exactly():
    rng = np.random.default_rng(7)
    for _ in range(20):
        occ, res, o = _random_map(rng)
        cm = CollisionMap(occ, occ, res, o)
        extent = np.array([occ.shape[1] * res, occ.shape[0] * res])
        # On, around and far off the grid (the ring walk must reach walls from outside).
        q = np.array([o.x, o.y]) + rng.uniform(-1.0, 2.0, (2000, 2)) * extent
        q[:4] = [[o.x + 300.0, o.y - 500.0], [1e13, 2.0], [np.nan, 0.0], [0.0, np.inf]]
        # Runs of nearby points, like outline points along an arc (the bound from the
        # previous point is in play there).
        q[1000:] = q[1000] + np.cumsum(rng.normal(0.0, 0.03, (1000, 2)), axis=0)
        got, ref = cm.clearance(q), _reference(occ, res, o, q)
        same = (got == ref) | (np.isnan(got) & np.isnan(ref))
        assert same.all(), (got[~same], ref[~same])


def test_points_inside_a_wall_measure_to_their_own_cell_centre():
    occ = np.zeros((20, 20), dtype=bool)
    occ[5:15, 5:15] = True  # a thick block: its middle cells are not border cells
    cm = CollisionMap(occ, occ, 0.1, Pose2D(0.0, 0.0, 0.0))
    d = cm.clearance(np.array([[1.01, 1.02], [0.2, 0.2]]))
    assert abs(d[0] - np.hypot(0.04, 0.03)) < 1e-12
    assert abs(d[1] - np.hypot(0.35, 0.35)) < 1e-12  # outside: to the corner cell's centre


def test_border_cells_equal_nonzero_of_the_border_mask():
    from sbamp_twin.planning.border_index import border_cells

    rng = np.random.default_rng(8)
    for _ in range(200):
        h, w = (int(v) for v in rng.integers(1, 50, 2))
        occ = rng.random((h, w)) < rng.random()
        rows, cols = border_cells(occ)
        ref_rows, ref_cols = np.nonzero(_border(occ))
        assert np.array_equal(rows, ref_rows) and np.array_equal(cols, ref_cols)


def test_one_point_and_per_run_minima_equal_the_clearance_bit_for_bit():
    # clearance_at is clearance of one point; clearance_min the minimum of clearance over
    # each run of points (bounded searches, NaN runs, empty runs)
    rng = np.random.default_rng(11)
    for _ in range(60):
        occ, res, o = _random_map(rng)
        cm = CollisionMap(occ, occ, res, o)
        xmin, ymin, xmax, ymax = cm.bounds
        n = int(rng.integers(1, 200))
        if rng.random() < 0.5:  # a walk of close points, as the outline along an arc
            start = (rng.uniform(xmin, xmax), rng.uniform(ymin, ymax))
            q = start + np.cumsum(rng.normal(scale=0.03, size=(n, 2)), axis=0)
        else:
            q = np.column_stack((rng.uniform(xmin - 1, xmax + 1, n),
                                 rng.uniform(ymin - 1, ymax + 1, n)))
        if rng.random() < 0.2:
            q[rng.integers(n)] = np.nan
        full = cm.clearance(q)
        for i in range(n):
            assert np.array_equal(cm.clearance_at(*q[i]), full[i], equal_nan=True)
        ends = np.concatenate((np.sort(rng.integers(0, n + 1, int(rng.integers(0, 5)))), [n]))
        got = cm.clearance_min(q, ends)
        lo = 0
        for g, hi in enumerate(ends):
            want = full[lo:hi].min() if hi > lo else np.inf
            assert np.array_equal(got[g], want, equal_nan=True)
            lo = hi


def test_the_index_built_in_one_pass_equals_the_index_of_border_cells():
    from sbamp_twin.planning.border_index import BorderIndex, border_cells

    rng = np.random.default_rng(12)
    for i in range(150):
        if i % 3:
            occ, res, o = _random_map(rng)
        else:  # scattered cells, full and empty grids, widths below one word
            h, w = (int(v) for v in rng.integers(1, 40, 2))
            occ = rng.random((h, w)) < rng.choice([0.0, 0.1, 0.6, 1.0])
            res, o = 0.05, Pose2D(float(rng.normal()), float(rng.normal()), 0.0)
        occ.setflags(write=False)
        rows, cols = border_cells(occ)
        fast = BorderIndex.from_occupied(occ, o.x, o.y, res)
        if rows.size == 0:
            assert fast is None
            continue
        ref = BorderIndex(rows, cols, np.column_stack((o.x + (cols + 0.5) * res,
                                                       o.y + (rows + 0.5) * res)), occ.shape)
        assert fast is not None
        for name in ("xs", "ys", "start"):
            a, b = getattr(ref, name), getattr(fast, name)
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
        assert (ref.tile, ref.tiles_r, ref.tiles_c) == (fast.tile, fast.tiles_r, fast.tiles_c)
