"""Uniform-grid bucket index over the RRT* tree's nodes (compiled kernels).

The growth kernel asks two questions per iteration: the node nearest a sample, and the nodes
within the rewiring radius of a new point. A linear scan answers both in O(n); this index
answers them from the few cells around the query. It is exact, not approximate: the nearest
query returns the same node as a scan with strict ``<`` (the lowest index among equal squared
distances, computed with the same expression), and the radius query returns the same indices
in ascending order, so a plan built with it is bit for bit the one built with the scan.

Layout: ``head[cell]`` is the first node of a cell and ``nxt[node]`` the next node of the same
cell (-1 ends a list). ``meta`` holds (x0, y0, cell size, columns, rows). The index is built
from the node positions at the start of each growth call (O(n), once per chunk of
iterations) and nodes are inserted as they are added; growth never moves or removes a node,
and pruning / re-rooting happen between calls, so the index never goes stale.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_MARGIN = 1e-9  # m, slack for rounding in cell coordinates and distance bounds
_MAX_CELLS = 1 << 18  # the cell size grows past the requested one rather than exceed this


@nb.njit(cache=True, nogil=True)
def grid_build(xy, n, x_lo, y_lo, x_hi, y_hi, cell, head, nxt):
    """Index nodes 0..n-1 in cells of size >= ``cell`` over the box and all nodes' extent.

    ``head`` is reallocated when too small; returns (head, meta).
    """
    for i in range(n):
        x_lo = min(x_lo, xy[i, 0])
        y_lo = min(y_lo, xy[i, 1])
        x_hi = max(x_hi, xy[i, 0])
        y_hi = max(y_hi, xy[i, 1])
    cs = max(cell, 1e-3)
    while True:
        nc = math.floor((x_hi - x_lo) / cs) + 1
        nr = math.floor((y_hi - y_lo) / cs) + 1
        if nc * nr <= _MAX_CELLS:
            break
        cs *= 2.0
    if head.shape[0] < nc * nr:
        head = np.empty(nc * nr, dtype=np.int64)
    head[: nc * nr] = -1
    meta = np.array([x_lo, y_lo, cs, float(nc), float(nr)])
    # Insert in descending order so each cell lists its nodes in ascending order.
    for i in range(n - 1, -1, -1):
        k = _cell_of(meta, xy[i, 0], xy[i, 1])
        nxt[i] = head[k]
        head[k] = i
    return head, meta


@nb.njit(cache=True, nogil=True)
def _col_row(meta, x, y):
    nc, nr = int(meta[3]), int(meta[4])
    c = min(max(math.floor((x - meta[0]) / meta[2]), 0), nc - 1)
    r = min(max(math.floor((y - meta[1]) / meta[2]), 0), nr - 1)
    return c, r


@nb.njit(cache=True, nogil=True)
def _cell_of(meta, x, y):
    c, r = _col_row(meta, x, y)
    return r * int(meta[3]) + c


@nb.njit(cache=True, nogil=True)
def grid_insert(meta, head, nxt, xy, i):
    """Add node i (its position already in ``xy``)."""
    k = _cell_of(meta, xy[i, 0], xy[i, 1])
    nxt[i] = head[k]
    head[k] = i


@nb.njit(cache=True, nogil=True, inline="always")
def _scan_cell(j, nxt, xy, sx, sy, best, d_best):
    while j >= 0:
        d = (xy[j, 0] - sx) ** 2 + (xy[j, 1] - sy) ** 2
        if d < d_best or (d == d_best and j < best):
            d_best = d
            best = j
        j = nxt[j]
    return best, d_best


@nb.njit(cache=True, nogil=True)
def grid_nearest(meta, head, nxt, xy, n, sx, sy):
    """(index, squared distance) of the node nearest (sx, sy); lowest index on ties.

    Cells are visited in square rings around the query's cell until every unvisited cell is
    provably farther than the best node found. When that would visit more cells than there
    are nodes (a query far from a sparse tree), a linear scan is cheaper and gives the same.
    """
    x0, y0, cs = meta[0], meta[1], meta[2]
    nc, nr = int(meta[3]), int(meta[4])
    cx, cy = _col_row(meta, sx, sy)
    best, d_best = 0, math.inf
    visited = 0
    k = 0
    while True:
        for r in range(max(cy - k, 0), min(cy + k, nr - 1) + 1):
            if r == cy - k or r == cy + k:  # top and bottom rows of the ring: every cell
                for c in range(max(cx - k, 0), min(cx + k, nc - 1) + 1):
                    best, d_best = _scan_cell(head[r * nc + c], nxt, xy, sx, sy, best, d_best)
                    visited += 1
            else:  # the rows between: the ring's two end cells
                if cx - k >= 0:
                    best, d_best = _scan_cell(head[r * nc + cx - k], nxt, xy, sx, sy, best,
                                              d_best)
                    visited += 1
                if cx + k < nc:
                    best, d_best = _scan_cell(head[r * nc + cx + k], nxt, xy, sx, sy, best,
                                              d_best)
                    visited += 1
        # Lower bound on the distance to any cell outside the (2k+1)^2 block.
        lb = math.inf
        if cx + k + 1 < nc:
            lb = min(lb, x0 + (cx + k + 1) * cs - sx)
        if cx - k - 1 >= 0:
            lb = min(lb, sx - (x0 + (cx - k) * cs))
        if cy + k + 1 < nr:
            lb = min(lb, y0 + (cy + k + 1) * cs - sy)
        if cy - k - 1 >= 0:
            lb = min(lb, sy - (y0 + (cy - k) * cs))
        if lb == math.inf:
            return best, d_best  # every cell visited
        if d_best < math.inf and math.sqrt(d_best) + _MARGIN < lb:
            return best, d_best
        k += 1
        if visited > n:
            break
    best, d_best = 0, math.inf
    for i in range(n):
        d = (xy[i, 0] - sx) ** 2 + (xy[i, 1] - sy) ** 2
        if d < d_best:
            d_best = d
            best = i
    return best, d_best


@nb.njit(cache=True, nogil=True)
def grid_within(meta, head, nxt, xy, n, px, py, radius, extra, near):
    """Fill ``near`` with the nodes within ``radius`` of (px, py), plus ``extra``, ascending.

    Membership is ``d2 <= radius**2`` with ``d2`` computed as a linear scan would, so the
    set, and after sorting the order, are the scan's. Returns the count.
    """
    x0, y0, cs = meta[0], meta[1], meta[2]
    nc, nr = int(meta[3]), int(meta[4])
    r2 = radius * radius
    # Clamped at both ends: a node outside the indexed box sits in the nearest edge cell.
    c_lo = min(max(math.floor((px - radius - _MARGIN - x0) / cs), 0), nc - 1)
    c_hi = min(max(math.floor((px + radius + _MARGIN - x0) / cs), 0), nc - 1)
    r_lo = min(max(math.floor((py - radius - _MARGIN - y0) / cs), 0), nr - 1)
    r_hi = min(max(math.floor((py + radius + _MARGIN - y0) / cs), 0), nr - 1)
    m = 0
    if (c_hi - c_lo + 1) * (r_hi - r_lo + 1) > n:
        for i in range(n):
            d2 = (xy[i, 0] - px) ** 2 + (xy[i, 1] - py) ** 2
            if d2 <= r2 or i == extra:
                near[m] = i
                m += 1
        return m
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            j = head[r * nc + c]
            while j >= 0:
                d2 = (xy[j, 0] - px) ** 2 + (xy[j, 1] - py) ** 2
                if d2 <= r2 and j != extra:
                    near[m] = j
                    m += 1
                j = nxt[j]
    if extra >= 0:
        near[m] = extra
        m += 1
    near[:m].sort()
    return m
