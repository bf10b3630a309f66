"""Compiled grid-traversal kernels shared by the occupancy grid and the collision map.

Pure numeric kernels (numba, ``cache=True``) over plain arrays, kept apart from the stateful
classes so they can be tested and timed on their own. Grid convention: ``grid[row, col]`` with
row = y; a world point ``(x, y)`` lies in cell ``(floor((y - oy) / res), floor((x - ox) / res))``.

Two traversals:
- ``segment_clear`` walks every cell a segment touches (a *supercover* walk: when the segment
  passes exactly through a cell corner both side cells are checked), so a collision check is
  exact for the grid, not a sampling of points along the edge.
- ``fuse_scan`` walks each beam with the classic Amanatides-Woo traversal (no supercover, so a
  beam grazing a wall corner does not erase it) and applies one log-odds update per cell per
  scan: a cell hit by any beam of the scan counts as a hit, otherwise as a miss. A per-cell
  scan stamp replaces a list of touched cells, so the update is applied on the first visit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)

# Segments closer than this (in cells) to a cell corner are treated as passing through it.
_CORNER_EPS = 1e-9


@nb.njit(cache=True, nogil=True, inline="always")
def _blocked_at(blocked: np.ndarray, r: int, c: int) -> bool:
    h, w = blocked.shape
    if r < 0 or c < 0 or r >= h or c >= w:
        return True  # off the map is never free
    return blocked[r, c] != 0


@nb.njit(cache=True, nogil=True)
def segment_clear(
    blocked: np.ndarray, ox: float, oy: float, res: float,
    ax: float, ay: float, bx: float, by: float,
) -> bool:
    """True if no cell touched by the segment a -> b is blocked (or off the map)."""
    x0 = (ax - ox) / res
    y0 = (ay - oy) / res
    x1 = (bx - ox) / res
    y1 = (by - oy) / res
    if not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(x1) and math.isfinite(y1)):
        return False
    c = math.floor(x0)
    r = math.floor(y0)
    c1 = math.floor(x1)
    r1 = math.floor(y1)
    if _blocked_at(blocked, r, c):
        return False
    dx = x1 - x0
    dy = y1 - y0
    step_c = 1 if dx > 0 else -1
    step_r = 1 if dy > 0 else -1
    t_dx = abs(1.0 / dx) if dx != 0.0 else math.inf
    t_dy = abs(1.0 / dy) if dy != 0.0 else math.inf
    if dx > 0:
        t_mx = (c + 1 - x0) * t_dx
    elif dx < 0:
        t_mx = (x0 - c) * t_dx
    else:
        t_mx = math.inf
    if dy > 0:
        t_my = (r + 1 - y0) * t_dy
    elif dy < 0:
        t_my = (y0 - r) * t_dy
    else:
        t_my = math.inf
    remaining = abs(c1 - c) + abs(r1 - r)
    while remaining > 0:
        if abs(t_mx - t_my) < _CORNER_EPS and remaining >= 2:
            # Through a corner: both side cells touch the segment's closure.
            if _blocked_at(blocked, r, c + step_c) or _blocked_at(blocked, r + step_r, c):
                return False
            c += step_c
            r += step_r
            t_mx += t_dx
            t_my += t_dy
            remaining -= 2
        elif t_mx < t_my:
            c += step_c
            t_mx += t_dx
            remaining -= 1
        else:
            r += step_r
            t_my += t_dy
            remaining -= 1
        if _blocked_at(blocked, r, c):
            return False
    return True


@nb.njit(cache=True, nogil=True)
def segments_clear(
    blocked: np.ndarray, ox: float, oy: float, res: float, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """Vectorised ``segment_clear`` over (N, 2) start and end points."""
    n = a.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = segment_clear(blocked, ox, oy, res, a[i, 0], a[i, 1], b[i, 0], b[i, 1])
    return out


@nb.njit(cache=True, nogil=True)
def _clip_to_box(x0: float, y0: float, x1: float, y1: float, w: float, h: float):
    """Liang-Barsky clip of a segment (in cell units) to [0, w) x [0, h).

    Returns (ok, t0, t1): the parameter interval of the segment inside the box.
    """
    t0 = 0.0
    t1 = 1.0
    dx = x1 - x0
    dy = y1 - y0
    lo_x = 0.0
    hi_x = w - 1e-9
    lo_y = 0.0
    hi_y = h - 1e-9
    for p, q in ((-dx, x0 - lo_x), (dx, hi_x - x0), (-dy, y0 - lo_y), (dy, hi_y - y0)):
        if p == 0.0:
            if q < 0.0:
                return False, 0.0, 0.0
        else:
            t = q / p
            if p < 0.0:
                if t > t1:
                    return False, 0.0, 0.0
                t0 = max(t0, t)
            else:
                if t < t0:
                    return False, 0.0, 0.0
                t1 = min(t1, t)
    return True, t0, t1


@nb.njit(cache=True, nogil=True)
def _stamp(count: np.ndarray, r: int, c: int, disk_r: np.ndarray, disk_c: np.ndarray, d: int):
    h, w = count.shape
    for k in range(disk_r.shape[0]):
        rr = r + disk_r[k]
        cc = c + disk_c[k]
        if 0 <= rr < h and 0 <= cc < w:
            count[rr, cc] += d


@nb.njit(cache=True, nogil=True, inline="always")
def _set_cell(logodds, known, occ, infl, w, i, l_new, l_thresh, disk_r, disk_c) -> int:
    """Store ``l_new`` in flat cell i; stamp or unstamp the inflation disk if it flips.

    Returns 1 if the cell's occupied state flipped, else 0.
    """
    logodds[i] = l_new
    known[i] = True
    now = l_new > l_thresh
    if now == (occ[i] != 0):
        return 0
    occ[i] = 1 if now else 0
    _stamp(infl, i // w, i % w, disk_r, disk_c, 1 if now else -1)
    return 1


@nb.njit(cache=True, nogil=True)
def fuse_scan(
    logodds: np.ndarray, known: np.ndarray, occ: np.ndarray, infl: np.ndarray,
    seen: np.ndarray, scan_id: int, ox: float, oy: float, res: float,
    lx: float, ly: float, lth: float, ranges: np.ndarray, angle_min: float, angle_inc: float,
    range_min: float, range_max: float, carve_m: float, carve_no_return: bool,
    l_hit: float, l_miss: float, l_min: float, l_max: float, l_thresh: float,
    disk_r: np.ndarray, disk_c: np.ndarray,
):
    """Fuse one scan taken from the laser pose (lx, ly, lth) into the grid.

    ``logodds`` (float32), ``known``, ``occ`` and ``seen`` (uint8) are flat views of
    the (H, W) grid; ``infl`` is the (H, W) inflation count. A beam is a return when its range
    is finite and within [range_min, range_max]; +inf beams (no return) carve ``carve_m``
    when ``carve_no_return``; NaN, -inf and other out-of-range beams are skipped.

    Each cell gets at most one update per scan, and a hit beats a miss: the end cells of the
    returns are updated first and stamped with ``scan_id`` in ``seen``, then every beam is
    walked from the laser (Amanatides-Woo, no supercover, so a beam grazing a wall corner does
    not erase it) and each cell not yet stamped gets a miss. Free space is carved to at most
    ``carve_m`` even for farther returns: long grazing beams cost the most cells and are the
    ones that wrongly erase wall cells near their end. A cell already at ``l_min`` is left
    alone without stamping it (a miss would not change it), which is most of the carved cells
    in a steady scene. The inflation count ``infl`` gets a disk added or removed whenever a
    cell's occupied state flips.

    Returns (cells changed, occupied flips, cells seen for the first time).
    """
    h, w = infl.shape
    n = ranges.shape[0]
    lmin32 = np.float32(l_min)
    x0 = (lx - ox) / res
    y0 = (ly - oy) / res
    carve_c = carve_m / res
    changed = 0
    flips = 0
    fresh = 0
    # Pass 1: the end cells of the returns.
    for k in range(n):
        r_m = ranges[k]
        if not (math.isfinite(r_m) and range_min <= r_m <= range_max):
            continue
        a = lth + angle_min + k * angle_inc
        c = math.floor(x0 + r_m / res * math.cos(a))
        r = math.floor(y0 + r_m / res * math.sin(a))
        if c < 0 or r < 0 or c >= w or r >= h:
            continue
        i = r * w + c
        if seen[i] == scan_id:
            continue
        seen[i] = scan_id
        if not known[i]:
            fresh += 1
        l_new = min(max(logodds[i] + l_hit, l_min), l_max)
        changed += 1
        flips += _set_cell(logodds, known, occ, infl, w, i, l_new, l_thresh, disk_r, disk_c)
    # Pass 2: the free cells along every beam, up to the return or the carve range.
    for k in range(n):
        r_m = ranges[k]
        if math.isfinite(r_m) and range_min <= r_m <= range_max:
            d = min(r_m / res, carve_c)
        elif carve_no_return and r_m == math.inf:
            d = carve_c
        else:
            continue
        a = lth + angle_min + k * angle_inc
        x1 = x0 + d * math.cos(a)
        y1 = y0 + d * math.sin(a)
        ok, t0, t1 = _clip_to_box(x0, y0, x1, y1, float(w), float(h))
        if not ok:
            continue
        sx = x0 + t0 * (x1 - x0)
        sy = y0 + t0 * (y1 - y0)
        fx = x1 if t1 >= 1.0 else x0 + t1 * (x1 - x0)
        fy = y1 if t1 >= 1.0 else y0 + t1 * (y1 - y0)
        c = int(sx)
        r = int(sy)
        dx = fx - sx
        dy = fy - sy
        step_c = 1 if dx > 0 else -1
        step_r = 1 if dy > 0 else -1
        t_dx = abs(1.0 / dx) if dx != 0.0 else math.inf
        t_dy = abs(1.0 / dy) if dy != 0.0 else math.inf
        t_mx = ((c + 1 - sx) if dx > 0 else (sx - c)) * t_dx if dx != 0.0 else math.inf
        t_my = ((r + 1 - sy) if dy > 0 else (sy - r)) * t_dy if dy != 0.0 else math.inf
        remaining = abs(int(fx) - c) + abs(int(fy) - r)
        i = r * w + c
        step_i = step_r * w
        while True:
            v = logodds[i]
            if v > lmin32 or not known[i]:
                if seen[i] != scan_id:
                    seen[i] = scan_id
                    if not known[i]:
                        fresh += 1
                    changed += 1
                    l_new = min(max(v + l_miss, l_min), l_max)
                    flips += _set_cell(logodds, known, occ, infl, w, i, l_new, l_thresh,
                                       disk_r, disk_c)
            if remaining <= 0:
                break
            if t_mx < t_my:
                c += step_c
                i += step_c
                t_mx += t_dx
            else:
                r += step_r
                i += step_i
                t_my += t_dy
            remaining -= 1
            # Float round-off near the clip boundary must never index off the grid.
            if c < 0 or c >= w or r < 0 or r >= h:
                break
    return changed, flips, fresh


def disk_offsets(radius_m: float, res: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell offsets (dr, dc) whose centres lie within ``radius_m`` of a cell's centre."""
    k = math.ceil(radius_m / res)
    dr, dc = np.mgrid[-k : k + 1, -k : k + 1]
    inside = (dr * dr + dc * dc) * res * res <= radius_m * radius_m + 1e-12
    return dr[inside].astype(np.int64), dc[inside].astype(np.int64)
