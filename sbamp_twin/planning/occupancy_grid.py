"""Log-odds occupancy grid fused from lidar scans (the paper's ``occupancy_grid_node``).

Each scan is traced from the laser pose: the cells along every beam become more likely free,
the end cell of a beam with a return more likely occupied. Log-odds are clamped so that a
removed obstacle clears after a few scans (4 with the defaults) and a new one appears after
one. The inflated view used for collision checks is kept up to date incrementally: whenever a
cell flips between occupied and free, a disk of the inflation radius is added to or removed
from a per-cell count, so ``collision_map()`` is a copy, not a distance transform.

The grid covers fixed ``bounds`` (the track's extent), the extent of a ``prior`` map, or, when
neither is known, a square rolling window re-centred on the car when it nears an edge.
"""

from __future__ import annotations

import math

import numpy as np

from sbamp_twin.controllers.scan_check import check_header
from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import OccupancyGrid, Pose2D, Scan
from sbamp_twin.planning import grid_kernels
from sbamp_twin.planning.collision_map import CollisionMap, inflate
from sbamp_twin.planning.config import GridConfig
from sbamp_twin.planning.grid_message import occupancy_percent
from sbamp_twin.planning.raycast import disk_offsets, fuse_scan


def _cells(bounds: tuple[float, float, float, float], res: float) -> float:
    """Cells of a grid over ``bounds`` (inf when they are not finite: checked below)."""
    xmin, ymin, xmax, ymax = (float(v) for v in bounds)
    cells = ((xmax - xmin) / res) * ((ymax - ymin) / res)
    return cells if math.isfinite(cells) else 0.0


class OccupancyGridMapper:
    """Fuses scans into a map-frame grid and hands out inflated collision snapshots."""

    def __init__(
        self, config: GridConfig = GridConfig(), *,
        bounds: tuple[float, float, float, float] | None = None,
        prior: OccupancyGrid | None = None,
    ) -> None:
        if not config.resolution > 0:
            raise UserInputError(f"GridConfig.resolution must be positive, got {config.resolution}")
        self.config = config
        self._disk = disk_offsets(config.inflation_radius, config.resolution)
        if bounds is not None and prior is None and _cells(bounds, config.resolution) > \
                config.max_track_cells:
            bounds = None  # too large for one grid: a rolling window around the car
        self._rolling = bounds is None and prior is None
        self._origin = (0.0, 0.0)
        self._alloc(0, 0)
        self._snapshot: CollisionMap | None = None
        if bounds is not None:
            xmin, ymin, xmax, ymax = (float(v) for v in bounds)
            if not (all(math.isfinite(v) for v in bounds) and xmax > xmin and ymax > ymin):
                raise UserInputError(f"grid bounds must be finite (xmin, ymin, xmax, ymax) with "
                                     f"max > min, got {bounds}")
            w = math.ceil((xmax - xmin) / config.resolution)
            h = math.ceil((ymax - ymin) / config.resolution)
            self._origin = (xmin, ymin)
            self._alloc(h, w)
        elif prior is not None:
            self._origin = (prior.origin.x, prior.origin.y)
            self._alloc(prior.height, prior.width)
        if prior is not None:
            self._load_prior(prior)

    # -- state ----------------------------------------------------------------------------
    def _alloc(self, h: int, w: int) -> None:
        self._logodds = np.zeros((h, w), dtype=np.float32)
        self._known = np.zeros((h, w), dtype=np.bool_)
        self._occ = np.zeros((h, w), dtype=np.uint8)
        self._infl = np.zeros((h, w), dtype=np.int32)
        # Scan stamp per cell: a cell whose stamp is the current scan's id was updated already.
        # uint8 keeps the arrays the traversal touches small (cache); cleared every 255 scans.
        self._seen = np.zeros(h * w, dtype=np.uint8)
        self._scan_id = 0

    def _recount(self) -> None:
        """Occupied cells and inflation counts from the log-odds, from scratch."""
        grid_kernels.recount(self._logodds, self.config.l_occupied, self._occ, self._infl,
                             self._disk[0], self._disk[1])

    def _load_prior(self, prior: OccupancyGrid) -> None:
        cfg = self.config
        if abs(prior.resolution - cfg.resolution) > 1e-9:
            raise UserInputError(f"prior map resolution {prior.resolution} m differs from "
                                 f"GridConfig.resolution {cfg.resolution} m; resample the map or "
                                 f"set GridConfig(resolution={prior.resolution})")
        h, w = self._logodds.shape
        # Offset of the prior's cell (0, 0) in this grid, in whole cells.
        dc = round((prior.origin.x - self._origin[0]) / cfg.resolution)
        dr = round((prior.origin.y - self._origin[1]) / cfg.resolution)
        r0, r1 = max(dr, 0), min(dr + prior.height, h)
        c0, c1 = max(dc, 0), min(dc + prior.width, w)
        if r0 >= r1 or c0 >= c1:
            return
        src = np.asarray(prior.data)[r0 - dr : r1 - dr, c0 - dc : c1 - dc]
        occ = src >= cfg.occupied_percent
        free = (src >= 0) & ~occ
        lo = self._logodds[r0:r1, c0:c1]
        lo[occ] = cfg.prior_occupied_logodds
        lo[free] = cfg.prior_free_logodds
        self._known[r0:r1, c0:c1] |= src >= 0
        self._recount()

    def _ensure_window(self, lx: float, ly: float) -> None:
        """Rolling mode: (re)place the window so the laser sits away from its edges."""
        cfg = self.config
        n = max(round(cfg.rolling_window_m / cfg.resolution), 8)
        h, w = self._logodds.shape
        if h:
            ox, oy = self._origin
            margin = 0.25 * n * cfg.resolution
            inside = (ox + margin <= lx < ox + w * cfg.resolution - margin
                      and oy + margin <= ly < oy + h * cfg.resolution - margin)
            if inside:
                return
        new_ox = math.floor(lx / cfg.resolution - n / 2) * cfg.resolution
        new_oy = math.floor(ly / cfg.resolution - n / 2) * cfg.resolution
        old = (self._logodds, self._known, self._origin)
        self._alloc(n, n)
        if h:
            dc = round((old[2][0] - new_ox) / cfg.resolution)
            dr = round((old[2][1] - new_oy) / cfg.resolution)
            r0, r1 = max(dr, 0), min(dr + h, n)
            c0, c1 = max(dc, 0), min(dc + w, n)
            if r0 < r1 and c0 < c1:
                self._logodds[r0:r1, c0:c1] = old[0][r0 - dr : r1 - dr, c0 - dc : c1 - dc]
                self._known[r0:r1, c0:c1] = old[1][r0 - dr : r1 - dr, c0 - dc : c1 - dc]
        self._origin = (new_ox, new_oy)
        self._recount()

    # -- public API ---------------------------------------------------------------------
    @property
    def origin(self) -> Pose2D:
        return Pose2D(self._origin[0], self._origin[1], 0.0)

    @property
    def shape(self) -> tuple[int, int]:
        rows, cols = self._logodds.shape
        return rows, cols

    def update(self, scan: Scan, laser_pose: Pose2D) -> int:
        """Fuse one scan taken at ``laser_pose`` (the laser frame in ``map``).

        Returns the number of cells whose log-odds changed. An empty scan, a scan with a
        broken header (non-finite angles or range limits: the traversal would leave the
        grid), a non-finite pose or beams that miss the map entirely leave the grid
        unchanged; NaN and -inf ranges are ignored. Returns carve free space for at most
        ``max_carve_range_m``; their end cells are marked occupied at any range.
        """
        if not laser_pose.is_finite() or check_header(scan, None) is not None:
            return 0
        cfg = self.config
        if self._rolling:
            self._ensure_window(laser_pose.x, laser_pose.y)
        self._scan_id += 1
        if self._scan_id > 255:
            self._seen[:] = 0
            self._scan_id = 1
        r = np.asarray(scan.ranges)
        if r.dtype != np.float32 and r.dtype != np.float64:
            r = r.astype(np.float64)
        changed, flips, fresh = fuse_scan(
            self._logodds.reshape(-1), self._known.reshape(-1), self._occ.reshape(-1),
            self._infl, self._seen, self._scan_id, self._origin[0], self._origin[1],
            cfg.resolution, laser_pose.x, laser_pose.y, laser_pose.theta, r,
            float(scan.angle_min), float(scan.angle_increment), float(scan.range_min),
            float(scan.range_max), min(float(scan.range_max), cfg.max_carve_range_m),
            cfg.carve_no_return, cfg.l_hit, cfg.l_miss, cfg.l_min, cfg.l_max, cfg.l_occupied,
            self._disk[0], self._disk[1])
        # The snapshot only depends on the occupied cells (and on the known ones when unknown
        # cells are blocked): keep it, and the planner's tree, while neither changed.
        if flips or (fresh and not cfg.unknown_is_free):
            self._snapshot = None
        return int(changed)

    def clear_footprint(self, pose: Pose2D, rear: float, front: float,
                        half_width: float) -> int:
        """Mark the cells under the car free: the car is there, so nothing else can be.

        ``rear`` / ``front`` (m, from ``pose`` along its heading) and ``half_width`` give
        the footprint; a cell is cleared when its centre lies inside it. Scans fused at a
        wrong pose (a localisation jump) can leave hits under the car, beside and behind
        the laser, where no beam ever passes to clear them: the car then sees itself
        inside an obstacle for good and stands still (nav2's costmaps clear the footprint
        for the same reason). Returns the number of cells that were occupied.
        """
        if not pose.is_finite():
            return 0
        x0, x1, hw = -float(rear), float(front), float(half_width)
        if x1 <= x0 or hw <= 0.0:
            return 0
        flipped = grid_kernels.clear_footprint(
            self._logodds, self._known, self._occ, self._infl, self._origin[0],
            self._origin[1], self.config.resolution, pose.x, pose.y, math.cos(pose.theta),
            math.sin(pose.theta), x0, x1, hw, self.config.l_min, self._disk[0], self._disk[1])
        if flipped:
            self._snapshot = None
        return int(flipped)

    def message(self, stamp: float) -> OccupancyGrid:
        """The grid as a ROS-style message: -1 unknown, else occupancy probability 0..100."""
        data = occupancy_percent(self._logodds, self._known)
        return OccupancyGrid(stamp, self.config.resolution, self.origin, data)

    def occupied(self) -> np.ndarray:
        """(H, W) bool copy of the cells currently considered occupied (not inflated)."""
        return self._occ.astype(bool)

    def collision_map(self) -> CollisionMap:
        """An immutable snapshot of the inflated view (cached until the next change)."""
        if self._snapshot is None:
            blocked, occupied, free = grid_kernels.snapshot(
                self._infl, self._known, self._occ, not self.config.unknown_is_free)
            self._snapshot = CollisionMap(blocked, occupied, self.config.resolution,
                                          self.origin, free_cells=free)
        return self._snapshot


__all__ = ["CollisionMap", "GridConfig", "OccupancyGridMapper", "inflate"]
