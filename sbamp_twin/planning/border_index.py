"""Exact nearest-wall distances on a grid: wall-border cell centres bucketed into tiles.

``CollisionMap.clearance`` is asked a few hundred points per control step (the car's
outline along short arcs), mostly one point at a time. A KD-tree answers exactly but spends
most of its time in Python and numpy call overhead on such small queries. This index gives
bit-identical distances from one compiled call: the border cell centres (the same float64
coordinates the tree held) are sorted into square tiles of ``tile`` x ``tile`` cells, and a
query visits rings of tiles around its own until no unvisited tile can hold a nearer centre.

Bit-identical because in 2-D the squared distance ``dx*dx + dy*dy`` is the same whatever
the order of the two terms, the square root is correctly rounded, and the minimum of the
squared distances is taken before it, just as the tree does. Points inside a wall are
compared against their own cell's centre with ``hypot``, exactly as before.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.messages import FloatArray

_TILE = 8  # cells per tile side: ~0.4 m at 5 cm, a few dozen border cells per wall tile
_FAR = 1e9  # |cell coordinate| beyond which a query scans every centre (no ring walk)


class BorderIndex:
    """Tile buckets of border cell centres, for ``CollisionMap.clearance``."""

    def __init__(self, rows: NDArray[np.int64], cols: NDArray[np.int64],
                 centres: FloatArray, shape: tuple[int, int], tile: int = _TILE) -> None:
        h, w = shape
        self.tile = int(tile)
        self.tiles_r = -(-h // self.tile)
        self.tiles_c = -(-w // self.tile)
        key = (rows // self.tile) * self.tiles_c + cols // self.tile
        order = np.argsort(key, kind="stable")
        self.xs = np.ascontiguousarray(centres[order, 0])
        self.ys = np.ascontiguousarray(centres[order, 1])
        counts = np.bincount(key, minlength=self.tiles_r * self.tiles_c)
        self.start = np.zeros(counts.size + 1, dtype=np.int64)
        np.cumsum(counts, out=self.start[1:])

    @classmethod
    def from_occupied(cls, occupied: NDArray[np.bool_], ox: float, oy: float, res: float,
                      tile: int = _TILE) -> BorderIndex | None:
        """The index of ``occupied``'s border cells (None if there is none), in one compiled
        pass: the same arrays as ``BorderIndex(*border_cells(occupied), centres, shape)``
        (cells in row-major order, bucketed stably by tile, centres at
        ``origin + (index + 0.5) * res``)."""
        occ = np.ascontiguousarray(occupied, dtype=np.bool_)
        flat = occ.reshape(-1)
        words = flat[: flat.shape[0] // 8 * 8].view(np.uint64)  # 8 cells per test
        self = cls.__new__(cls)
        h, w = occ.shape
        self.tile = int(tile)
        self.tiles_r = -(-h // self.tile)
        self.tiles_c = -(-w // self.tile)
        self.xs, self.ys, self.start = _bucket_border_cells(
            occ, words, self.tile, self.tiles_r, self.tiles_c, float(ox), float(oy), float(res))
        return self if self.xs.shape[0] else None

    def distances(self, q: FloatArray, occupied: NDArray[np.bool_], ox: float, oy: float,
                  res: float) -> FloatArray:
        """(N, 2) float64 -> (N,) distances; NaN for non-finite points."""
        out = np.empty(q.shape[0])
        _clearance(q, self.xs, self.ys, self.start, self.tiles_r, self.tiles_c, self.tile,
                   occupied, ox, oy, res, out)
        return out

    def distance(self, qx: float, qy: float, occupied: NDArray[np.bool_], ox: float,
                 oy: float, res: float) -> float:
        """``distances`` of the one point (qx, qy)."""
        return float(_clearance_one(qx, qy, self.xs, self.ys, self.start, self.tiles_r,
                                    self.tiles_c, self.tile, occupied, ox, oy, res))

    def min_distances(self, q: FloatArray, ends: NDArray[np.int64],
                      occupied: NDArray[np.bool_], ox: float, oy: float,
                      res: float) -> FloatArray:
        """The minimum of ``distances`` over each run of points ``q[ends[g - 1]:ends[g]]``
        (``ends[-1]`` = 0): (G,), inf for an empty run, NaN for a run with a non-finite
        point."""
        out = np.empty(ends.shape[0])
        _clearance_min(q, ends, self.xs, self.ys, self.start, self.tiles_r, self.tiles_c,
                       self.tile, occupied, ox, oy, res, out)
        return out


@nb.njit(cache=True, nogil=True)
def _bucket_border_cells(occupied: np.ndarray, words: np.ndarray, tile: int, tiles_r: int,
                         tiles_c: int, ox: float, oy: float,
                         res: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(xs, ys, start) of ``BorderIndex`` for the border cells of ``occupied``: found as
    ``border_cells`` finds them (``words`` is the grid as uint64, so eight free cells are
    skipped per test), then counted and placed per tile in that order (a stable sort).
    Row, column and tile indices are carried along, not divided out per cell."""
    h, w = occupied.shape
    n = h * w
    rows = np.empty(n, dtype=np.int64)
    cols = np.empty(n, dtype=np.int64)
    m = 0
    n_words = words.shape[0]
    for k in range(n_words + 1):
        if k < n_words:
            if words[k] == 0:
                continue
            lo, hi = k * 8, k * 8 + 8
        else:
            lo, hi = n_words * 8, n  # the cells after the last whole word
        if lo >= hi:
            continue
        r = lo // w
        c = lo - r * w
        for _ in range(lo, hi):
            if occupied[r, c] and (
                    r == 0 or c == 0 or r == h - 1 or c == w - 1 or not occupied[r - 1, c]
                    or not occupied[r + 1, c] or not occupied[r, c - 1]
                    or not occupied[r, c + 1]):
                rows[m] = r
                cols[m] = c
                m += 1
            c += 1
            if c == w:
                c = 0
                r += 1
    row_tile = np.arange(h) // tile
    col_tile = np.arange(w) // tile
    start = np.zeros(tiles_r * tiles_c + 1, dtype=np.int64)
    for q in range(m):
        start[row_tile[rows[q]] * tiles_c + col_tile[cols[q]] + 1] += 1
    for t in range(tiles_r * tiles_c):
        start[t + 1] += start[t]
    fill = start[:-1].copy()
    xs = np.empty(m)
    ys = np.empty(m)
    for q in range(m):
        t = row_tile[rows[q]] * tiles_c + col_tile[cols[q]]
        xs[fill[t]] = ox + (cols[q] + 0.5) * res
        ys[fill[t]] = oy + (rows[q] + 0.5) * res
        fill[t] += 1
    return xs, ys, start


@nb.njit(cache=True, nogil=True)
def border_cells(occupied: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) in row-major order of the occupied cells with at least one 4-neighbour
    that is not occupied or off the grid: ``np.nonzero`` of ``collision_map._border``."""
    h, w = occupied.shape
    flat = np.empty(h * w, dtype=np.int64)
    m = 0
    for r in range(h):
        for c in range(w):
            if not occupied[r, c]:
                continue
            if (r == 0 or c == 0 or r == h - 1 or c == w - 1 or not occupied[r - 1, c]
                    or not occupied[r + 1, c] or not occupied[r, c - 1]
                    or not occupied[r, c + 1]):
                flat[m] = r * w + c
                m += 1
    rows = np.empty(m, dtype=np.int64)
    cols = np.empty(m, dtype=np.int64)
    for k in range(m):
        rows[k] = flat[k] // w
        cols[k] = flat[k] % w
    return rows, cols


@nb.njit(cache=True, nogil=True)
def _scan_tile(qx: float, qy: float, xs: np.ndarray, ys: np.ndarray, start: np.ndarray,
               t: int, best: float) -> float:
    for p in range(start[t], start[t + 1]):
        dx = qx - xs[p]
        dy = qy - ys[p]
        sq = dx * dx + dy * dy
        if sq < best:
            best = sq
    return best


@nb.njit(cache=True, nogil=True, inline="always")
def _visit(qx: float, qy: float, xs: np.ndarray, ys: np.ndarray, start: np.ndarray, i: int,
           j: int, tiles_c: int, ox: float, oy: float, span: float, best: float) -> float:
    """Scan tile (i, j) unless its whole extent is farther than the best so far.

    The skip test has a 1e-9 m^2 slack, far above the rounding of the box corners, so a
    tile is only skipped when none of its centres could be as near as ``best``: the
    minimum, and so the result, is the same as scanning every tile.
    """
    t = i * tiles_c + j
    if start[t] == start[t + 1]:
        return best
    x0 = ox + j * span
    y0 = oy + i * span
    dx = max(x0 - qx, qx - (x0 + span), 0.0)
    dy = max(y0 - qy, qy - (y0 + span), 0.0)
    if dx * dx + dy * dy > best + 1e-9:
        return best
    return _scan_tile(qx, qy, xs, ys, start, t, best)


@nb.njit(cache=True, nogil=True)
def _nearest_sq(qx: float, qy: float, xs: np.ndarray, ys: np.ndarray, start: np.ndarray,
                tiles_r: int, tiles_c: int, tile: int, ox: float, oy: float,
                res: float, bound: float) -> float:
    """Smallest squared distance from (qx, qy) to any centre.

    ``bound`` must exceed that distance (``inf`` if unknown): it only prunes the search.
    If no centre comes below it, the result is ``bound`` itself and the caller retries.
    """
    fc = (qx - ox) / res
    fr = (qy - oy) / res
    best = bound
    if abs(fc) > _FAR or abs(fr) > _FAR:
        for t in range(tiles_r * tiles_c):
            best = _scan_tile(qx, qy, xs, ys, start, t, best)
        return best
    i0 = math.floor(fr / tile)
    j0 = math.floor(fc / tile)
    kmax = max(abs(i0), abs(i0 - (tiles_r - 1)), abs(j0), abs(j0 - (tiles_c - 1)))
    span = tile * res
    for k in range(kmax + 1):
        for i in range(max(i0 - k, 0), min(i0 + k, tiles_r - 1) + 1):
            if i == i0 - k or i == i0 + k:
                for j in range(max(j0 - k, 0), min(j0 + k, tiles_c - 1) + 1):
                    best = _visit(qx, qy, xs, ys, start, i, j, tiles_c, ox, oy, span, best)
            else:
                if j0 - k >= 0 and j0 - k < tiles_c:
                    best = _visit(qx, qy, xs, ys, start, i, j0 - k, tiles_c, ox, oy, span, best)
                if k > 0 and j0 + k >= 0 and j0 + k < tiles_c:
                    best = _visit(qx, qy, xs, ys, start, i, j0 + k, tiles_c, ox, oy, span, best)
        # Every centre in ring k + 1 or beyond is more than (k * tile + 0.5) cells away.
        lb = k * tile * res
        if best <= lb * lb:
            break
    return best


@nb.njit(cache=True, nogil=True)
def _clearance(q: np.ndarray, xs: np.ndarray, ys: np.ndarray, start: np.ndarray,
               tiles_r: int, tiles_c: int, tile: int, occupied: np.ndarray, ox: float,
               oy: float, res: float, out: np.ndarray) -> None:
    h, w = occupied.shape
    px = math.nan
    py = math.nan
    pd = math.inf  # the previous point's distance to the border
    for n in range(q.shape[0]):
        qx = q[n, 0]
        qy = q[n, 1]
        if not (math.isfinite(qx) and math.isfinite(qy)):
            out[n] = math.nan
            continue
        # Consecutive points lie close together (outline points along an arc): the previous
        # distance plus the step bounds this one (triangle inequality). Any bound gives the
        # same minimum: if a centre comes below it, so does the nearest one, and tiles are
        # only pruned against values above the minimum; if none does, search again.
        bound = math.inf
        if math.isfinite(pd):
            ub = pd + math.hypot(qx - px, qy - py)
            bound = ub * ub * (1.0 + 1e-9) + 1e-9
        sq = _nearest_sq(qx, qy, xs, ys, start, tiles_r, tiles_c, tile, ox, oy, res, bound)
        if sq >= bound:  # nothing below the bound (cannot happen): search without it
            sq = _nearest_sq(qx, qy, xs, ys, start, tiles_r, tiles_c, tile, ox, oy, res,
                             math.inf)
        d = math.sqrt(sq)
        px = qx
        py = qy
        pd = d
        # Points inside a wall: their own cell is occupied and may be nearer than the border.
        r = math.floor((qy - oy) / res)
        c = math.floor((qx - ox) / res)
        if r >= 0 and r < h and c >= 0 and c < w and occupied[r, c]:
            cx = ox + (c + 0.5) * res
            cy = oy + (r + 0.5) * res
            own = math.hypot(qx - cx, qy - cy)
            if own < d:
                d = own
        out[n] = d


@nb.njit(cache=True, nogil=True, inline="always")
def _own_cell(qx: float, qy: float, occupied: np.ndarray, ox: float, oy: float,
              res: float) -> float:
    """Distance to the point's own cell centre if that cell is occupied, else inf."""
    h, w = occupied.shape
    r = math.floor((qy - oy) / res)
    c = math.floor((qx - ox) / res)
    if r >= 0 and r < h and c >= 0 and c < w and occupied[r, c]:
        return math.hypot(qx - (ox + (c + 0.5) * res), qy - (oy + (r + 0.5) * res))
    return math.inf


@nb.njit(cache=True, nogil=True)
def _clearance_one(qx: float, qy: float, xs: np.ndarray, ys: np.ndarray, start: np.ndarray,
                   tiles_r: int, tiles_c: int, tile: int, occupied: np.ndarray, ox: float,
                   oy: float, res: float) -> float:
    """``_clearance`` of one point (with no previous point: no bound)."""
    if not (math.isfinite(qx) and math.isfinite(qy)):
        return math.nan
    d = math.sqrt(_nearest_sq(qx, qy, xs, ys, start, tiles_r, tiles_c, tile, ox, oy, res,
                              math.inf))
    own = _own_cell(qx, qy, occupied, ox, oy, res)
    return own if own < d else d


@nb.njit(cache=True, nogil=True)
def _clearance_min(q: np.ndarray, ends: np.ndarray, xs: np.ndarray, ys: np.ndarray,
                   start: np.ndarray, tiles_r: int, tiles_c: int, tile: int,
                   occupied: np.ndarray, ox: float, oy: float, res: float,
                   out: np.ndarray) -> None:
    """Per run of points, the minimum of what ``_clearance`` gives each of them.

    The same minimum, found with less search: each point's border search is bounded by
    the run's minimum so far, so a point that cannot come below it stops early (a bound
    only prunes: if a centre is below it, the nearest one is found exactly, as in
    ``_clearance``; if none is, the point's distance is at least the minimum so far and
    only its own occupied cell, measured exactly, can still be nearer). The bound has the
    same relative slack as ``_clearance``'s, far above the rounding of the squares.
    """
    px = math.nan
    py = math.nan
    pd = math.inf  # the previous point's exact distance to the border (inf: unknown)
    lo = 0
    for g in range(ends.shape[0]):
        hi = ends[g]
        best = math.inf
        for n in range(lo, hi):
            qx = q[n, 0]
            qy = q[n, 1]
            if not (math.isfinite(qx) and math.isfinite(qy)):
                best = math.nan  # as np.min over a NaN distance
                break
            b_run = best * best * (1.0 + 1e-9) + 1e-9 if math.isfinite(best) else math.inf
            b_prev = math.inf
            if math.isfinite(pd):
                ub = pd + math.hypot(qx - px, qy - py)
                b_prev = ub * ub * (1.0 + 1e-9) + 1e-9
            bound = min(b_run, b_prev)
            sq = _nearest_sq(qx, qy, xs, ys, start, tiles_r, tiles_c, tile, ox, oy, res,
                             bound)
            if sq >= bound and b_prev < b_run:  # the previous point's bound (cannot happen)
                sq = _nearest_sq(qx, qy, xs, ys, start, tiles_r, tiles_c, tile, ox, oy, res,
                                 b_run)
                bound = b_run
            own = _own_cell(qx, qy, occupied, ox, oy, res)
            if sq >= bound:  # no border centre below the run's minimum
                pd = math.inf
                d = own
            else:
                d = math.sqrt(sq)
                px = qx
                py = qy
                pd = d
                if own < d:
                    d = own
            if d < best:
                best = d
        out[g] = best
        lo = hi
