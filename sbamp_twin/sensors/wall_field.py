"""Static walls as a Euclidean distance field, ray-marched by sphere tracing (numba).

On imported F1TENTH maps with curved walls the track is thousands of box geoms, and one
812-ray ``mj_multiRay`` costs milliseconds (FIELD-NOTES: ~9.4 ms on Spielberg), because
every ray visits every geom. The walls do not move, so they are rasterised once per world
into an occupancy grid and its distance transform (``scipy.ndimage.distance_transform_edt``),
and each beam is marched through it: long sphere-tracing steps while far from walls, then
an exact cell-by-cell traversal (Amanatides-Woo) near them, so a beam stops exactly at the
boundary of the first occupied cell it enters. The cost depends on the free distance along
the beams, not on the number of geoms.

Accuracy. When the walls lie on a lattice (every box edge on a common grid of pitch
``res``, as ``map_import`` writes them: one cell of the map = one lattice cell), the grid is
that lattice and the occupied cells are exactly the walls: ranges equal the exact cast up
to float rounding (~1e-6 m from the 6-decimal XML). Otherwise (cylinders, boxes off the
lattice) a cell is occupied when it overlaps a wall, so no thin wall is missed and every
hit point lies within one cell (``res``) of the wall's surface; the range is short by at
most ``res / cos(incidence)``. Walls are vertical prisms: a pitched beam is marched in
the plane and scaled by its horizontal component, so it cannot pass over a wall top as the
exact 3-D cast could at long range (tilts of the car are ~0.1 deg).
"""

from __future__ import annotations

import hashlib
import math
import struct
from dataclasses import dataclass

import mujoco
import numba
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.errors import UserInputError

DEFAULT_RESOLUTION = 0.05  # m, grid pitch when the walls lie on no lattice
_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
_PAD = 2  # free cells around the walls' bounds
_SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class WallField:
    """Occupancy and distance (in cells) of the static walls on a grid in a rotated frame.

    A world point p maps to grid coordinates ``R(-yaw) (p - origin) / resolution``; cell
    (row j, column i) spans [i, i+1) x [j, j+1) there.
    """

    occupied: NDArray[np.uint8]  # (ny, nx), 1 where a wall is
    distance: NDArray[np.float32]  # (ny, nx), cells from each cell centre to the nearest wall's
    resolution: float  # m per cell
    origin: NDArray[np.float64]  # (2,) world xy of the grid's corner (0, 0)
    yaw: float  # rad, rotation of the grid axes in the world
    exact: bool  # the walls lie on the grid's lattice: ranges equal the exact cast

    def to_grid(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """World points (..., 2) in grid coordinates (cells)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        d = np.asarray(xy, dtype=np.float64) - self.origin
        return np.stack((c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]),
                        axis=-1) / self.resolution

    def cast(self, origin: NDArray[np.float64], dirs: NDArray[np.float64], range_max: float,
             out: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distances (m) along 3-D unit ``dirs`` (N, 3) from ``origin`` to the walls, -1 for
        no wall within ``range_max``; written into ``out`` (N,)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        # to_grid of one point, in scalars (the same arithmetic, a fraction of the cost)
        px, py = float(origin[0]) - self.origin[0], float(origin[1]) - self.origin[1]
        res = self.resolution
        _march(self.occupied, self.distance, (c * px + s * py) / res, (-s * px + c * py) / res,
               np.ascontiguousarray(dirs[:, 0]), np.ascontiguousarray(dirs[:, 1]), c, s,
               1.0 / res, range_max, out)
        return out


@numba.njit(cache=True, nogil=True)
def _march(occ, dist, ox, oy, dx, dy, c, s, inv_res, range_max, out):  # pragma: no cover
    # Only ``dist`` is read: an occupied cell is one at distance 0 (one array to fetch per
    # step, not two); ``occ`` stays in the signature for the callers.
    #
    # Each beam: long sphere-tracing steps while far from the walls, then an exact walk
    # of the cells it crosses (Amanatides-Woo) near them. The sphere steps of two beams
    # run interleaved (two independent dependency chains: ~30% faster on one core), the
    # rest beam by beam; every beam does the same arithmetic as it would alone.
    ny, nx = dist.shape
    n = dx.shape[0]
    # The first step from the origin is the same for every beam that starts there: taken
    # once (t = 0 + free exactly as the loop would, so the ranges are the same).
    first = 0.0
    if 0.0 <= ox < nx and 0.0 <= oy < ny:
        d0 = dist[min(int(oy), ny - 1), min(int(ox), nx - 1)]
        if d0 - _SQRT2 >= 1.0:
            first = d0 - _SQRT2
    # per beam: grid-unit direction, metres per cell along it, t now, t at the end, state
    us, vs, scales = np.empty(n), np.empty(n), np.empty(n)
    ts, t_ends = np.empty(n), np.empty(n)
    state = np.zeros(n, np.int64)  # 0 done, 1 marching, 2 near a wall (cell walk next)
    for k in range(n):
        # The beam in grid units: horizontal unit direction (ux, uy); `scale` turns cells
        # along the horizontal projection into metres along the 3-D beam.
        gx = c * dx[k] + s * dy[k]
        gy = -s * dx[k] + c * dy[k]
        h = math.sqrt(gx * gx + gy * gy)
        out[k] = -1.0
        if h < 1e-12:
            continue
        ux, uy = gx / h, gy / h
        scale = 1.0 / (inv_res * h)
        t_end = range_max / scale
        # Clip to the grid rectangle (outside it there are no walls).
        t0, t1 = 0.0, t_end
        if abs(ux) < 1e-15:
            if ox < 0.0 or ox >= nx:
                continue
        else:
            a, b = (0.0 - ox) / ux, (nx - ox) / ux
            t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if abs(uy) < 1e-15:
            if oy < 0.0 or oy >= ny:
                continue
        else:
            a, b = (0.0 - oy) / uy, (ny - oy) / uy
            t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t0 >= t1:
            continue
        t = t0
        if t == 0.0 and first > 0.0 and t < t1:
            t = t + first
        us[k], vs[k], scales[k], ts[k], t_ends[k], state[k] = ux, uy, scale, t, t1, 1
    # Sphere steps, beams k and k + 1 together. Every point of an occupied cell is at
    # least dist - sqrt(2) from any point of cell (j, i): the centre distance less both
    # cells' half diagonals.
    for k in range(0, n - 1, 2):
        ra, rb = state[k] == 1, state[k + 1] == 1
        ta, tb = ts[k], ts[k + 1]
        ua, va, ub, vb = us[k], vs[k], us[k + 1], vs[k + 1]
        t1a, t1b = t_ends[k], t_ends[k + 1]
        while ra or rb:
            if ra:
                if ta >= t1a:
                    ra = False
                    state[k] = 0
                else:
                    i = max(min(int(ox + ta * ua), nx - 1), 0)
                    j = max(min(int(oy + ta * va), ny - 1), 0)
                    d = dist[j, i]
                    if d == 0.0:
                        out[k] = ta * scales[k]
                        ra = False
                        state[k] = 0
                    elif d - _SQRT2 >= 1.0:
                        ta += d - _SQRT2
                    else:
                        ra = False
                        state[k] = 2
            if rb:
                if tb >= t1b:
                    rb = False
                    state[k + 1] = 0
                else:
                    i = max(min(int(ox + tb * ub), nx - 1), 0)
                    j = max(min(int(oy + tb * vb), ny - 1), 0)
                    d = dist[j, i]
                    if d == 0.0:
                        out[k + 1] = tb * scales[k + 1]
                        rb = False
                        state[k + 1] = 0
                    elif d - _SQRT2 >= 1.0:
                        tb += d - _SQRT2
                    else:
                        rb = False
                        state[k + 1] = 2
        ts[k], ts[k + 1] = ta, tb
    # The rest of each beam (the cell walk, any further sphere steps), one by one.
    for k in range(n):
        if state[k] == 0:
            continue
        ux, uy, t, t1 = us[k], vs[k], ts[k], t_ends[k]
        step_i = 1 if ux > 0.0 else -1
        step_j = 1 if uy > 0.0 else -1
        edge_i = 1 if ux > 0.0 else 0
        edge_j = 1 if uy > 0.0 else 0
        x_axis, y_axis = abs(ux) >= 1e-15, abs(uy) >= 1e-15
        hit = -1.0
        while t < t1:
            i = min(int(ox + t * ux), nx - 1)
            j = min(int(oy + t * uy), ny - 1)
            i, j = max(i, 0), max(j, 0)
            d = dist[j, i]
            if d == 0.0:
                hit = t
                break
            free = d - _SQRT2
            if free >= 1.0:
                t += free
                continue
            # Near a wall: walk the cells the beam crosses, exactly, until it enters an
            # occupied one or comes back into open space. A crossing is recomputed only on
            # the axis just stepped (same values as computing both every cell).
            tx = ((i + edge_i) - ox) / ux if x_axis else 1e300
            ty = ((j + edge_j) - oy) / uy if y_axis else 1e300
            while True:
                if tx < ty:
                    t, i = tx, i + step_i
                    if t >= t1 or i < 0 or i >= nx:
                        t = t1
                        break
                    tx = ((i + edge_i) - ox) / ux
                else:
                    t, j = ty, j + step_j
                    if t >= t1 or j < 0 or j >= ny:
                        t = t1
                        break
                    ty = ((j + edge_j) - oy) / uy
                d = dist[j, i]
                if d == 0.0:
                    hit = t
                    break
                if d - _SQRT2 >= 2.0:  # open space again: back to long steps
                    break
            if hit >= 0.0:
                break
        if hit >= 0.0:
            out[k] = hit * scales[k]
    return out


# -- building ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _Footprint:
    kind: int  # _BOX or _CYLINDER
    centre: NDArray[np.float64]  # (2,) world xy
    yaw: float  # rad
    half: tuple[float, float]  # box half extents, or (radius, radius)


def wall_footprints(model: mujoco.MjModel, data: mujoco.MjData, geom_ids: NDArray[np.int64],
                    height: float) -> list[_Footprint]:
    """Planar footprints of the static wall geoms that cross the plane z = ``height``.

    Raises ``UserInputError`` for a geom the field cannot represent (not an upright box or
    cylinder): use the exact lidar mode on such tracks.
    """
    out = []
    for g in geom_ids:
        g = int(g)
        kind = int(model.geom_type[g])
        mat = data.geom_xmat[g].reshape(3, 3)
        name = model.geom(g).name or f"#{g}"
        if kind not in (_BOX, _CYLINDER) or abs(mat[2, 2]) < 1.0 - 1e-9:
            raise UserInputError(
                f"wall geom {name!r} is not an upright box or cylinder: the lidar's distance "
                "field cannot represent it (set LidarConfig.mode = 'exact')"
            )
        size = model.geom_size[g]
        hz = size[2] if kind == _BOX else size[1]
        if abs(data.geom_xpos[g][2] - height) > hz:
            continue  # below or above the scan plane: the beams pass it
        half = (float(size[0]), float(size[1])) if kind == _BOX else (float(size[0]),) * 2
        out.append(_Footprint(kind, data.geom_xpos[g][:2].copy(),
                              math.atan2(mat[1, 0], mat[0, 0]), half))
    return out


def footprints_digest(footprints: list[_Footprint]) -> bytes:
    """A digest of every footprint's kind, centre, yaw and extents, bit for bit: equal
    digests build equal fields."""
    h = hashlib.blake2b(digest_size=16)
    for f in footprints:
        h.update(struct.pack("<i5d", f.kind, float(f.centre[0]), float(f.centre[1]), f.yaw,
                             f.half[0], f.half[1]))
    return h.digest()


def _lattice(edges: NDArray[np.float64], pitch: float) -> bool:
    k = (edges - edges.min()) / pitch
    return bool(np.all(np.abs(k - np.rint(k)) < 1e-3))


def build_wall_field(footprints: list[_Footprint], resolution: float | None = None
                     ) -> WallField:
    """Rasterise wall footprints and take their distance transform.

    ``resolution`` None: the walls' own lattice when all are boxes on one (pitch = the
    smallest box side, or that divided down to <= 5 cm), else ``DEFAULT_RESOLUTION``.
    """
    if not footprints:
        raise UserInputError("the track has no static walls in the lidar plane to rasterise")
    boxes = [f for f in footprints if f.kind == _BOX]
    # Grid axes along the boxes when they all share one yaw (mod 90 deg): imported maps do.
    yaw = 0.0
    if boxes:
        q = np.array([f.yaw % (0.5 * math.pi) for f in boxes])
        q = np.where(q > 0.5 * math.pi - 1e-7, q - 0.5 * math.pi, q)
        if np.ptp(q) < 1e-7:
            yaw = float(q[0])
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, s], [-s, c]])  # world -> grid axes

    def local(f: _Footprint) -> tuple[NDArray[np.float64], float]:
        return rot @ f.centre, f.yaw - yaw

    # Extents in the grid axes; an aligned box is [lo, hi] exactly.
    lo, hi, aligned = [], [], []
    for f in footprints:
        p, a = local(f)
        if f.kind == _BOX:
            ca, sa = abs(math.cos(a)), abs(math.sin(a))
            ext = np.array([ca * f.half[0] + sa * f.half[1], sa * f.half[0] + ca * f.half[1]])
            aligned.append(min(ca, sa) < 1e-7)
        else:
            ext = np.array(f.half)
            aligned.append(False)
        lo.append(p - ext)
        hi.append(p + ext)
    lo_a, hi_a, aligned_a = np.array(lo), np.array(hi), np.array(aligned)
    exact = bool(aligned_a.all())
    if resolution is None:
        resolution = DEFAULT_RESOLUTION
        if exact:
            # the smallest box side, else that divided down to <= 5 cm (coarser cells,
            # fewer steps per beam, the same exact ranges)
            side = float(np.min(hi_a - lo_a))
            for pitch in (side, side / max(1, math.ceil(side / DEFAULT_RESOLUTION - 1e-9))):
                if all(_lattice(np.concatenate((lo_a[:, a], hi_a[:, a])), pitch)
                       for a in (0, 1)):
                    resolution = pitch
                    break
            else:
                exact = False
    else:
        if resolution <= 0.0:
            raise UserInputError(f"lidar field_resolution must be > 0 m, got {resolution}")
        exact = exact and all(
            _lattice(np.concatenate((lo_a[:, a], hi_a[:, a])), resolution) for a in (0, 1))
    res = float(resolution)
    corner = lo_a.min(axis=0) - _PAD * res  # grid frame
    shape = np.ceil((hi_a.max(axis=0) + _PAD * res - corner) / res).astype(int)
    nx, ny = int(shape[0]), int(shape[1])
    if nx * ny > 64_000_000:
        raise UserInputError(
            f"the lidar's wall grid would be {nx}x{ny} cells at {res:g} m: raise "
            "LidarConfig.field_resolution or use mode 'exact'"
        )
    occ = np.zeros((ny, nx), dtype=np.uint8)
    for f, a_lo, a_hi, is_aligned in zip(footprints, lo_a, hi_a, aligned_a, strict=True):
        g_lo, g_hi = (a_lo - corner) / res, (a_hi - corner) / res
        if is_aligned:
            if exact:  # cells whose centres are inside: exactly the box on its lattice
                i0, j0 = np.ceil(g_lo - 0.5 - 1e-6).astype(int)
                i1, j1 = np.floor(g_hi - 0.5 + 1e-6).astype(int)
            else:  # cells the box overlaps (conservative)
                i0, j0 = np.floor(g_lo + 1e-9).astype(int)
                i1, j1 = np.ceil(g_hi - 1e-9).astype(int) - 1
            occ[max(j0, 0):j1 + 1, max(i0, 0):i1 + 1] = 1
            continue
        # Cells the footprint overlaps (conservative: thin walls are never lost).
        i0, j0 = np.floor(g_lo).astype(int)
        i1, j1 = np.floor(g_hi).astype(int)
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1))
        p, a = local(f)
        cx = corner[0] + (ii + 0.5) * res - p[0]
        cy = corner[1] + (jj + 0.5) * res - p[1]
        half_cell = 0.5 * res
        if f.kind == _CYLINDER:
            # Distance from the circle's centre to the cell square.
            ex = np.maximum(np.abs(cx) - half_cell, 0.0)
            ey = np.maximum(np.abs(cy) - half_cell, 0.0)
            inside = ex * ex + ey * ey <= f.half[0] ** 2
        else:  # separating axes of a rotated box and the cell square
            ca, sa = math.cos(a), math.sin(a)
            u = np.abs(ca * cx + sa * cy) <= f.half[0] + half_cell * (abs(ca) + abs(sa))
            v = np.abs(-sa * cx + ca * cy) <= f.half[1] + half_cell * (abs(ca) + abs(sa))
            inside = u & v  # the grid's own axes are covered by the extents above
        occ[jj[inside], ii[inside]] = 1
    distance = ndimage.distance_transform_edt(occ == 0).astype(np.float32)
    origin = np.array([c * corner[0] - s * corner[1], s * corner[0] + c * corner[1]])
    return WallField(occ, distance, res, origin, yaw, exact)
