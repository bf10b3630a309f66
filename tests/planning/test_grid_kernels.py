"""The mapper's compiled whole-grid passes (planning/grid_kernels.py) give, bit for bit, what
the numpy expressions they replaced gave: written out here as the reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import convolve

from sbamp_twin.planning import grid_kernels
from sbamp_twin.planning.raycast import disk_offsets


def _grid(rng: np.random.Generator, h: int = 60, w: int = 90):
    logodds = rng.choice(np.float32([-1.0, -0.45, 0.0, 0.4, 0.40000001, 0.85, 2.0]), (h, w))
    logodds += rng.normal(0.0, 0.3, (h, w)).astype(np.float32) * (rng.random((h, w)) < 0.5)
    known = rng.random((h, w)) < 0.7
    return logodds, known


@pytest.mark.parametrize("seed", range(6))
def test_recount_is_the_convolution_of_the_occupied_cells_with_the_disk(seed: int) -> None:
    rng = np.random.default_rng(seed)
    logodds, _ = _grid(rng)
    l_occ = float(rng.choice([0.4, 0.0, 1.0]))
    dr, dc = disk_offsets(float(rng.uniform(0.05, 0.4)), 0.05)
    occ = np.zeros(logodds.shape, dtype=np.uint8)
    infl = np.full(logodds.shape, 7, dtype=np.int32)  # stale counts are overwritten
    grid_kernels.recount(logodds, l_occ, occ, infl, dr, dc)
    expected_occ = (logodds > l_occ).astype(np.uint8)  # numpy: float32 against float32(l_occ)
    k = int(max(np.abs(dr).max(), np.abs(dc).max()))
    kernel = np.zeros((2 * k + 1, 2 * k + 1), dtype=np.int32)
    kernel[dr + k, dc + k] = 1
    np.testing.assert_array_equal(occ, expected_occ)
    np.testing.assert_array_equal(infl, convolve(expected_occ.astype(np.int32), kernel,
                                                 mode="constant", cval=0))


@pytest.mark.parametrize("unknown_blocks", [False, True])
def test_snapshot_arrays_are_the_numpy_masks(unknown_blocks: bool) -> None:
    rng = np.random.default_rng(1)
    _, known = _grid(rng)
    infl = rng.integers(-1, 3, known.shape).astype(np.int32) * (rng.random(known.shape) < 0.3)
    occ = (rng.random(known.shape) < 0.1).astype(np.uint8)
    blocked, occupied, free = grid_kernels.snapshot(infl, known, occ, unknown_blocks)
    expected = infl > 0
    if unknown_blocks:
        expected |= ~known
    assert blocked.dtype == np.uint8 and occupied.dtype == np.bool_ and free.dtype == np.int64
    np.testing.assert_array_equal(blocked, expected.astype(np.uint8))
    np.testing.assert_array_equal(occupied, occ.astype(bool))
    np.testing.assert_array_equal(free, np.flatnonzero(~expected.ravel()))


def _numpy_clear(logodds, known, occ, infl, origin, res, pose, x0, x1, hw, l_min, disk):
    """OccupancyGridMapper.clear_footprint as numpy expressions (the former implementation)."""
    px, py, th = pose
    c, s = math.cos(th), math.sin(th)
    corners = np.array([[x0, -hw], [x1, -hw], [x1, hw], [x0, hw]]) @ np.array(
        [[c, -s], [s, c]]).T + np.array([px, py])
    h, w = logodds.shape
    c0, r0 = np.floor((corners.min(axis=0) - origin) / res).astype(int)
    c1, r1 = np.ceil((corners.max(axis=0) - origin) / res).astype(int)
    c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, w), min(r1, h)
    if c0 >= c1 or r0 >= r1:
        return 0
    cols, rows = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
    cx = origin[0] + (cols + 0.5) * res - px
    cy = origin[1] + (rows + 0.5) * res - py
    lx, ly = c * cx + s * cy, -s * cx + c * cy
    inside = (lx >= x0) & (lx <= x1) & (np.abs(ly) <= hw)
    rows, cols = rows[inside], cols[inside]
    logodds[rows, cols] = np.minimum(logodds[rows, cols], l_min)
    known[rows, cols] = True
    flipped = occ[rows, cols] > 0
    fr, fc = rows[flipped], cols[flipped]
    occ[fr, fc] = 0
    rr, cc = (fr[:, None] + disk[0][None, :]).ravel(), (fc[:, None] + disk[1][None, :]).ravel()
    ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
    np.subtract.at(infl, (rr[ok], cc[ok]), 1)
    return int(flipped.sum())


def test_footprint_clearing_matches_the_numpy_expressions_exactly() -> None:
    rng = np.random.default_rng(2)
    res, origin = 0.05, np.array([-1.3, 0.7])
    disk = disk_offsets(0.3, res)
    total = 0
    for _ in range(400):
        logodds, known = _grid(rng, 40, 50)
        occ = np.zeros(logodds.shape, dtype=np.uint8)
        infl = np.zeros(logodds.shape, dtype=np.int32)
        grid_kernels.recount(logodds, 0.4, occ, infl, *disk)
        # poses on, near and off the grid; cell-aligned poses put centres on the edges
        px, py = origin + rng.uniform(-0.5, 3.0, 2)
        if rng.random() < 0.3:
            px, py = origin + rng.integers(0, 50, 2) * res
        th = float(rng.choice([0.0, math.pi / 2, rng.uniform(-7.0, 7.0)]))
        x0, x1, hw = (-float(rng.uniform(0.0, 0.3)), float(rng.uniform(0.0, 0.8)),
                      float(rng.uniform(0.0, 0.4)))
        mine = [a.copy() for a in (logodds, known, occ, infl)]
        n = grid_kernels.clear_footprint(*mine, origin[0], origin[1], res, px, py, math.cos(th),
                                         math.sin(th), x0, x1, hw, -1.0, *disk)
        assert n == _numpy_clear(logodds, known, occ, infl, origin, res, (px, py, th), x0, x1,
                                 hw, -1.0, disk)
        for a, b in zip(mine, (logodds, known, occ, infl), strict=True):
            np.testing.assert_array_equal(a, b)
        total += n
    assert total > 100  # the poses do clear occupied cells
