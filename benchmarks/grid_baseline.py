"""The grid update as first committed (6e11e5b), kept as the baseline the benchmark times.

Two passes per scan: every beam is walked to its full length marking cells in a scratch
array and recording them in a list, then each listed cell is updated. Only the benchmark
imports this module; the package uses ``sbamp_twin.planning.raycast.fuse_scan``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from sbamp_twin.messages import Pose2D, Scan
from sbamp_twin.planning.occupancy_grid import OccupancyGridMapper
from sbamp_twin.planning.raycast import _clip_to_box, _stamp


@nb.njit(cache=True)
def legacy_fuse_scan(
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



class LegacyMapper(OccupancyGridMapper):
    """``OccupancyGridMapper`` with the first committed update path (for timing only)."""

    def update(self, scan: Scan, laser_pose: Pose2D) -> int:
        if not laser_pose.is_finite() or scan.num_beams == 0:
            return 0
        cfg = self.config
        mark = getattr(self, "_mark", None)
        if mark is None or mark.shape != self._logodds.shape:
            mark = self._mark = np.zeros(self._logodds.shape, dtype=np.uint8)
        r = np.asarray(scan.ranges, dtype=np.float64)
        hit = scan.valid_mask()
        use = hit | np.isposinf(r) if cfg.carve_no_return else hit.copy()
        if not use.any():
            return 0
        carve = min(scan.range_max, cfg.max_carve_range_m)
        dist = np.where(hit, r, carve)[use]
        ang = scan.angles()[use] + laser_pose.theta
        ex = laser_pose.x + dist * np.cos(ang)
        ey = laser_pose.y + dist * np.sin(ang)
        n = legacy_fuse_scan(self._logodds, self._known, self._occ, self._infl, mark,
                             self._origin[0], self._origin[1], cfg.resolution,
                             laser_pose.x, laser_pose.y, ex, ey, hit[use], cfg.l_hit,
                             cfg.l_miss, cfg.l_min, cfg.l_max, cfg.l_occupied,
                             self._disk[0], self._disk[1])
        if n:
            self._snapshot = None
        return int(n)
