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
  scan: a cell hit by any beam of the scan counts as a hit, otherwise as a miss.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# Segments closer than this (in cells) to a cell corner are treated as passing through it.
_CORNER_EPS = 1e-9


@nb.njit(cache=True, inline="always")
def _blocked_at(blocked: np.ndarray, r: int, c: int) -> bool:
    h, w = blocked.shape
    if r < 0 or c < 0 or r >= h or c >= w:
        return True  # off the map is never free
    return blocked[r, c] != 0


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def segments_clear(
    blocked: np.ndarray, ox: float, oy: float, res: float, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """Vectorised ``segment_clear`` over (N, 2) start and end points."""
    n = a.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = segment_clear(blocked, ox, oy, res, a[i, 0], a[i, 1], b[i, 0], b[i, 1])
    return out


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def _stamp(count: np.ndarray, r: int, c: int, disk_r: np.ndarray, disk_c: np.ndarray, d: int):
    h, w = count.shape
    for k in range(disk_r.shape[0]):
        rr = r + disk_r[k]
        cc = c + disk_c[k]
        if 0 <= rr < h and 0 <= cc < w:
            count[rr, cc] += d


@nb.njit(cache=True)
def fuse_scan(
    logodds: np.ndarray, known: np.ndarray, occ: np.ndarray, infl: np.ndarray,
    mark: np.ndarray, ox: float, oy: float, res: float,
    lx: float, ly: float, ex: np.ndarray, ey: np.ndarray, is_hit: np.ndarray,
    l_hit: float, l_miss: float, l_min: float, l_max: float, l_thresh: float,
    disk_r: np.ndarray, disk_c: np.ndarray,
) -> int:
    """Fuse one scan: beams from (lx, ly) to (ex[i], ey[i]); ``is_hit[i]`` marks a return.

    Updates the log-odds, the ``known`` mask, the occupied state and the inflation counts
    (a disk stamp added or removed whenever a cell's occupied state flips). ``mark`` is an
    all-zero uint8 scratch array of the grid's shape; it is left all-zero. Returns the number
    of cells updated.
    """
    h, w = logodds.shape
    touched = np.empty(max(64, 4 * ex.shape[0] * 8), dtype=np.int64)
    n_t = 0
    x0 = (lx - ox) / res
    y0 = (ly - oy) / res
    for i in range(ex.shape[0]):
        x1 = (ex[i] - ox) / res
        y1 = (ey[i] - oy) / res
        ok, t0, t1 = _clip_to_box(x0, y0, x1, y1, float(w), float(h))
        if not ok:
            continue
        end_inside = t1 >= 1.0
        sx = x0 + t0 * (x1 - x0)
        sy = y0 + t0 * (y1 - y0)
        fx = x0 + t1 * (x1 - x0)
        fy = y0 + t1 * (y1 - y0)
        c = int(sx)
        r = int(sy)
        c1 = int(fx)
        r1 = int(fy)
        dx = fx - sx
        dy = fy - sy
        step_c = 1 if dx > 0 else -1
        step_r = 1 if dy > 0 else -1
        t_dx = abs(1.0 / dx) if dx != 0.0 else math.inf
        t_dy = abs(1.0 / dy) if dy != 0.0 else math.inf
        t_mx = ((c + 1 - sx) if dx > 0 else (sx - c)) * t_dx if dx != 0.0 else math.inf
        t_my = ((r + 1 - sy) if dy > 0 else (sy - r)) * t_dy if dy != 0.0 else math.inf
        remaining = abs(c1 - c) + abs(r1 - r)
        while True:
            last = remaining <= 0
            value = 2 if (last and end_inside and is_hit[i]) else 1
            if mark[r, c] == 0:
                if n_t >= touched.shape[0]:
                    grown = np.empty(2 * touched.shape[0], dtype=np.int64)
                    grown[:n_t] = touched[:n_t]
                    touched = grown
                touched[n_t] = r * w + c
                n_t += 1
                mark[r, c] = value
            elif value > mark[r, c]:
                mark[r, c] = value
            if last:
                break
            if t_mx < t_my:
                c += step_c
                t_mx += t_dx
            else:
                r += step_r
                t_my += t_dy
            remaining -= 1
            # Float round-off near the clip boundary must never index off the grid.
            if c < 0 or c >= w or r < 0 or r >= h:
                break
    for k in range(n_t):
        r = touched[k] // w
        c = touched[k] % w
        l = logodds[r, c] + (l_hit if mark[r, c] == 2 else l_miss)
        l = min(max(l, l_min), l_max)
        logodds[r, c] = l
        known[r, c] = True
        mark[r, c] = 0
        now = l > l_thresh
        if now != (occ[r, c] != 0):
            occ[r, c] = 1 if now else 0
            _stamp(infl, r, c, disk_r, disk_c, 1 if now else -1)
    return n_t


def disk_offsets(radius_m: float, res: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell offsets (dr, dc) whose centres lie within ``radius_m`` of a cell's centre."""
    k = math.ceil(radius_m / res)
    dr, dc = np.mgrid[-k : k + 1, -k : k + 1]
    inside = (dr * dr + dc * dc) * res * res <= radius_m * radius_m + 1e-12
    return dr[inside].astype(np.int64), dc[inside].astype(np.int64)
