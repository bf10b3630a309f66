"""An immutable snapshot of the inflated occupancy grid for collision queries.

``CollisionMap`` implements ``messages.FreeSpace``: the planners and controllers ask it whether
points and straight segments are free for the car's centre, and how far a point is from the
nearest (uninflated) obstacle. Inflation by the car's half width plus a margin turns the car
into a point, so a free segment means the car's footprint, slid along it, touches no wall.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import convolve

from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import FloatArray, OccupancyGrid, Pose2D
from sbamp_twin.planning.border_index import BorderIndex
from sbamp_twin.planning.config import GridConfig
from sbamp_twin.planning.raycast import disk_offsets, segment_clear, segments_clear


def inflate(occupied: NDArray[np.bool_], radius_m: float, res: float) -> NDArray[np.bool_]:
    """Cells whose centre lies within ``radius_m`` of an occupied cell's centre."""
    dr, dc = disk_offsets(radius_m, res)
    k = int(max(np.abs(dr).max(), np.abs(dc).max())) if dr.size else 0
    kernel = np.zeros((2 * k + 1, 2 * k + 1), dtype=np.int32)
    kernel[dr + k, dc + k] = 1
    counts = convolve(occupied.astype(np.int32), kernel, mode="constant", cval=0)
    return counts > 0


class CollisionMap:
    """Read-only collision queries on one inflated grid (``messages.FreeSpace``).

    ``blocked`` is True where the car's centre may not be: inflated occupied cells, and unknown
    cells when the map was built with ``unknown_is_free=False``. ``occupied`` are the raw
    (uninflated) occupied cells used for ``clearance``. ``free_cells``: the flat indices of
    the cells not blocked, ascending, when the caller has them (else found on first use).
    """

    def __init__(
        self, blocked: NDArray[np.bool_] | NDArray[np.uint8], occupied: NDArray[np.bool_],
        resolution: float, origin: Pose2D, *, free_cells: NDArray[np.int64] | None = None,
    ) -> None:
        if blocked.shape != occupied.shape or blocked.ndim != 2:
            raise UserInputError(
                f"blocked {blocked.shape} and occupied {occupied.shape} must be equal 2-D shapes"
            )
        if not resolution > 0:
            raise UserInputError(f"grid resolution must be positive, got {resolution}")
        self._blocked = np.ascontiguousarray(blocked, dtype=np.uint8)
        self._blocked.setflags(write=False)
        self._occupied = np.array(occupied, dtype=bool)
        self._occupied.setflags(write=False)
        self.resolution = float(resolution)
        self.origin = origin
        self._index: BorderIndex | None = None
        self._no_border = False  # set once the grid is known to have no occupied cell
        self._free_cells: NDArray[np.int64] | None = free_cells

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_grid(cls, grid: OccupancyGrid, config: GridConfig | None = None) -> CollisionMap:
        """Build from an ``OccupancyGrid`` message (a prior map, a rasterised track, a test)."""
        cfg = config if config is not None else GridConfig()
        data = np.asarray(grid.data)
        occupied = data >= cfg.occupied_percent
        blocked = inflate(occupied, cfg.inflation_radius, grid.resolution)
        if not cfg.unknown_is_free:
            blocked |= data < 0
        return cls(blocked, occupied, grid.resolution, grid.origin)

    # -- geometry -----------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (height, width) in cells."""
        rows, cols = self._blocked.shape
        return rows, cols

    @property
    def blocked(self) -> NDArray[np.uint8]:
        """(H, W) uint8, 1 where the car's centre may not be (read-only view)."""
        return self._blocked

    @property
    def occupied(self) -> NDArray[np.bool_]:
        return self._occupied

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the grid in metres."""
        h, w = self.shape
        ox, oy = self.origin.x, self.origin.y
        return ox, oy, ox + w * self.resolution, oy + h * self.resolution

    def contains(self, xy: FloatArray) -> NDArray[np.bool_]:
        """(N, 2) -> (N,) True where the point is on the map (finite and inside the extent)."""
        p = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        xmin, ymin, xmax, ymax = self.bounds
        with np.errstate(invalid="ignore"):
            return (p[:, 0] >= xmin) & (p[:, 0] < xmax) & (p[:, 1] >= ymin) & (p[:, 1] < ymax)

    # -- FreeSpace ----------------------------------------------------------------------
    def points_free(self, xy: FloatArray) -> NDArray[np.bool_]:
        """(N, 2) -> (N,) True where the inflated grid is free; off-map or NaN is not free."""
        p = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        out = self.contains(p)
        if out.any():
            q = p[out]
            col = np.floor((q[:, 0] - self.origin.x) / self.resolution).astype(np.int64)
            row = np.floor((q[:, 1] - self.origin.y) / self.resolution).astype(np.int64)
            h, w = self.shape
            np.clip(col, 0, w - 1, out=col)
            np.clip(row, 0, h - 1, out=row)
            out[out] = self._blocked[row, col] == 0
        return out

    def segment_free(self, a: FloatArray, b: FloatArray) -> bool:
        """True if every cell the straight segment a -> b touches is free."""
        a = np.asarray(a, dtype=np.float64).reshape(2)
        b = np.asarray(b, dtype=np.float64).reshape(2)
        return bool(segment_clear(self._blocked, self.origin.x, self.origin.y, self.resolution,
                                  a[0], a[1], b[0], b[1]))

    def segments_free(self, a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
        """Vectorised ``segment_free`` over (N, 2) start and end points."""
        a = np.ascontiguousarray(np.atleast_2d(a), dtype=np.float64)
        b = np.ascontiguousarray(np.atleast_2d(b), dtype=np.float64)
        if a.shape != b.shape or a.shape[1] != 2:
            raise UserInputError(f"segments need (N, 2) start and end points, got {a.shape}, "
                                 f"{b.shape}")
        return segments_clear(self._blocked, self.origin.x, self.origin.y, self.resolution, a, b)

    def clearance(self, xy: FloatArray) -> FloatArray:
        """(N, 2) -> (N,) metres from each point to the nearest occupied cell's centre.

        An index of the occupied cells that border non-occupied space (built once per
        snapshot, on first use; see ``border_index``) gives the exact Euclidean distance:
        from any point outside the walls the nearest occupied cell is a border cell, and a
        point inside a wall is at most its own cell's centre away. The cost grows with the
        length of the wall outlines, not with wall area or grid area. ``inf`` when nothing
        is occupied; NaN points give NaN.
        """
        p = np.ascontiguousarray(np.atleast_2d(xy), dtype=np.float64)
        index = self._border_index()
        if index is None:
            return np.full(p.shape[0], np.inf)
        return index.distances(p, self._occupied, self.origin.x, self.origin.y,
                               self.resolution)

    def clearance_at(self, x: float, y: float) -> float:
        """``clearance`` of the one point (x, y), as a float (the control step's query)."""
        index = self._border_index()
        if index is None:
            return math.inf
        return index.distance(float(x), float(y), self._occupied, self.origin.x,
                              self.origin.y, self.resolution)

    def clearance_min(self, xy: FloatArray, ends: NDArray[np.int64]) -> FloatArray:
        """(N, 2) points, (G,) run ends -> (G,) the smallest ``clearance`` over each run
        ``xy[ends[g - 1]:ends[g]]`` (the first from 0): bit-identical to the minimum of
        ``clearance``, found with less search (see ``border_index._clearance_min``). An
        empty run gives inf, a run with a NaN point NaN."""
        p = np.ascontiguousarray(np.atleast_2d(xy), dtype=np.float64)
        e = np.ascontiguousarray(ends, dtype=np.int64)
        index = self._border_index()
        if index is None:
            return np.full(e.shape[0], np.inf)
        return index.min_distances(p, e, self._occupied, self.origin.x, self.origin.y,
                                   self.resolution)

    def _border_index(self) -> BorderIndex | None:
        """The index of border cells (built on first use; None when nothing is occupied)."""
        if self._index is None and not self._no_border:
            # the border cells of _border(occupied), bucketed (see BorderIndex.from_occupied)
            self._index = BorderIndex.from_occupied(self._occupied, self.origin.x,
                                                    self.origin.y, self.resolution)
            self._no_border = self._index is None  # nothing occupied: inf, without a rescan
        return self._index

    # -- sampling support ---------------------------------------------------------------
    def free_cells(self) -> NDArray[np.int64]:
        """Flat indices (row * W + col) of all free cells, cached (for uniform sampling)."""
        if self._free_cells is None:
            self._free_cells = np.flatnonzero(self._blocked.ravel() == 0).astype(np.int64)
        return self._free_cells

    def nearest_free(self, xy: FloatArray, max_radius_m: float) -> FloatArray | None:
        """Centre of the free cell nearest to ``xy`` within ``max_radius_m``, or None."""
        p = np.asarray(xy, dtype=np.float64).reshape(2)
        if not np.all(np.isfinite(p)):
            return None
        k = int(np.ceil(max_radius_m / self.resolution))
        h, w = self.shape
        c0 = int(np.floor((p[0] - self.origin.x) / self.resolution))
        r0 = int(np.floor((p[1] - self.origin.y) / self.resolution))
        rlo, rhi = max(r0 - k, 0), min(r0 + k + 1, h)
        clo, chi = max(c0 - k, 0), min(c0 + k + 1, w)
        if rlo >= rhi or clo >= chi:
            return None
        rows, cols = np.nonzero(self._blocked[rlo:rhi, clo:chi] == 0)
        if rows.size == 0:
            return None
        centres = np.column_stack((self.origin.x + (cols + clo + 0.5) * self.resolution,
                                   self.origin.y + (rows + rlo + 0.5) * self.resolution))
        d = np.linalg.norm(centres - p, axis=1)
        i = int(np.argmin(d))
        return centres[i] if d[i] <= max_radius_m else None


def _border(occupied: NDArray[np.bool_] | NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Occupied cells with at least one 4-neighbour that is not occupied (or off-grid)."""
    occ = np.asarray(occupied) != 0
    padded = np.pad(occ, 1, constant_values=False)
    interior = (padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:])
    return occ & ~interior
