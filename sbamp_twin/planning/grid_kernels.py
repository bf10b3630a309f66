"""Compiled whole-grid passes of the occupancy grid mapper (``occupancy_grid``).

A collision snapshot per planning cycle, the car's footprint cleared per scan and the
inflation counts rebuilt when the rolling window moves used to be several numpy passes
each (comparisons, casts, copies, ``flatnonzero``, a convolution). Here each is one loop
with the same arithmetic, so the grids are bit for bit the ones the numpy code made.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.planning.raycast import _stamp


@nb.njit(cache=True, nogil=True)
def snapshot(infl, known, occ, unknown_blocks):
    """The arrays of one ``CollisionMap``: (blocked uint8: inflated or, when
    ``unknown_blocks``, never seen; occupied bool; flat indices of the free cells, ascending).
    Branch-free flat loops (they vectorise): a few times faster than the numpy masks and
    ``flatnonzero``.
    """
    h, w = infl.shape
    n = h * w
    blocked = np.empty((h, w), dtype=np.uint8)
    occupied = np.empty((h, w), dtype=np.bool_)
    b_flat, o_flat = blocked.reshape(-1), occupied.reshape(-1)
    i_flat, k_flat, c_flat = infl.reshape(-1), known.reshape(-1), occ.reshape(-1)
    n_blocked = 0
    if unknown_blocks:
        for i in range(n):
            b = np.uint8(i_flat[i] > 0) | np.uint8(not k_flat[i])
            b_flat[i] = b
            n_blocked += b
    else:
        for i in range(n):
            b = np.uint8(i_flat[i] > 0)
            b_flat[i] = b
            n_blocked += b
    for i in range(n):
        o_flat[i] = c_flat[i] != 0
    free = np.empty(n - n_blocked + 1, dtype=np.int64)  # one spare: written, never kept
    k = 0
    for i in range(n):
        free[k] = i
        k += 1 - b_flat[i]
    return blocked, occupied, free[: n - n_blocked]


@nb.njit(cache=True, nogil=True)
def clear_footprint(logodds, known, occ, infl, ox, oy, res, px, py, c, s, x0, x1, hw, l_min,
                    disk_r, disk_c):
    """Mark free the cells whose centre lies in the rectangle [x0, x1] x [-hw, hw] of the
    pose (px, py) with heading cosine / sine (c, s); returns how many were occupied.

    A cleared cell's log-odds drop to ``l_min`` (float32, as ``np.minimum`` gives) and its
    inflation disk is removed if it was occupied. Only the cells of the rectangle's bounding
    box, one cell wider on each side, are tested: cells farther out are half a cell or more
    outside it.
    """
    h, w = infl.shape
    lo_x = lo_y = math.inf
    hi_x = hi_y = -math.inf
    for bx, by in ((x0, -hw), (x1, -hw), (x1, hw), (x0, hw)):
        wx = px + c * bx - s * by
        wy = py + s * bx + c * by
        lo_x, hi_x = min(lo_x, wx), max(hi_x, wx)
        lo_y, hi_y = min(lo_y, wy), max(hi_y, wy)
    c0 = max(math.floor((lo_x - ox) / res) - 1, 0)
    r0 = max(math.floor((lo_y - oy) / res) - 1, 0)
    c1 = min(math.ceil((hi_x - ox) / res) + 1, w)
    r1 = min(math.ceil((hi_y - oy) / res) + 1, h)
    lmin32 = np.float32(l_min)
    flipped = 0
    for r in range(r0, r1):
        cy = oy + (r + 0.5) * res - py
        for col in range(c0, c1):
            cx = ox + (col + 0.5) * res - px
            lx = c * cx + s * cy
            ly = (-s) * cx + c * cy
            if not (lx >= x0 and lx <= x1 and abs(ly) <= hw):
                continue
            if logodds[r, col] > lmin32:
                logodds[r, col] = lmin32
            known[r, col] = True
            if occ[r, col] > 0:
                occ[r, col] = 0
                _stamp(infl, r, col, disk_r, disk_c, -1)
                flipped += 1
    return flipped


@nb.njit(cache=True, nogil=True)
def recount(logodds, l_occupied, occ, infl, disk_r, disk_c):
    """Occupied cells from the log-odds (``logodds > float32(l_occupied)``, numpy's
    comparison of a float32 grid with a Python float) and the inflation counts from scratch:
    the number of occupied cells whose disk covers each cell."""
    h, w = infl.shape
    thresh = np.float32(l_occupied)
    infl[:, :] = 0
    for r in range(h):
        for c in range(w):
            if logodds[r, c] > thresh:
                occ[r, c] = 1
                _stamp(infl, r, c, disk_r, disk_c, 1)
            else:
                occ[r, c] = 0
