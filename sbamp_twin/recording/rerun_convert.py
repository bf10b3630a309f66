"""Our messages as Rerun archetypes and Arrow columns, placed in the ``map`` frame.

Rerun's conventions that matter here (rerun 0.41, read from its docs and viewer source):
- ``GridMap``: ``translation`` / ``quaternion`` are the pose of the image's *lower-left*
  corner, and image buffers are row-major with row 0 at the *top* (the viewer spans the
  texture from local (0, height * cell) downwards; Rerun's own ROS importer flips
  ``nav_msgs/OccupancyGrid`` rows for the same reason). ROS grids store row 0 at the
  origin, the lowest y, so their rows are sent flipped (``grid_image_rows``).
- ``Points3D`` / ``LineStrips3D`` / ``Arrows3D`` positions are in their entity's frame; the
  map's entities carry no transform except ``map/car`` (the car's pose), so map-frame
  points are drawn where they are.
"""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import rerun as rr

from sbamp_twin.messages import Obstacle, OccupancyGrid

# Scan hits and tree nodes are drawn rounded to this grid (2^-10 m, ~1 mm: the rounding is
# at most 0.5 mm, far below the 6 mm tree lines and the scan points). Their float32 values
# then end in zero bits that the file's compression removes: scans take ~38% fewer bytes,
# trees ~13%. A power of two, so the rounding is exact in float32.
POSITION_QUANTUM_M = 2.0**-10


def quantized(a: np.ndarray) -> np.ndarray:
    """float32 ``a`` rounded to ``POSITION_QUANTUM_M``, in place; returns ``a``."""
    a *= np.float32(1.0 / POSITION_QUANTUM_M)
    np.rint(a, out=a)
    a *= np.float32(POSITION_QUANTUM_M)
    return a


def xyz(xy: np.ndarray, z: float) -> np.ndarray:
    """(N, 2) planar points as (N, 3) float32 at height ``z``."""
    xy = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
    return np.column_stack((xy, np.full(len(xy), z, dtype=np.float32)))


def equal_strips(strips: np.ndarray) -> pa.Array:
    """(S, K, 3) strips of K points each as an Arrow LineStrip3D array, built in one go
    (rerun's own converter walks the strips in Python: ~1 us per strip)."""
    s, k = strips.shape[:2]
    dtype = rr.components.LineStrip3DBatch._ARROW_DATATYPE
    inner = rr.components.Position3DBatch(strips.reshape(-1, 3)).as_arrow_array()
    offsets = pa.array(np.arange(0, s * k + 1, k, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, inner, type=dtype)


def ragged_strips(strips: list[np.ndarray]) -> pa.Array:
    """Strips of any lengths ((K_i, 3) each) as one Arrow LineStrip3D array, built from the
    stacked points and their offsets (rerun's converter takes ~20 us per strip)."""
    dtype = rr.components.LineStrip3DBatch._ARROW_DATATYPE
    lengths = np.fromiter((len(q) for q in strips), dtype=np.int64, count=len(strips))
    points = (np.concatenate([np.asarray(q, dtype=np.float32).reshape(-1, 3) for q in strips])
              if strips else np.zeros((0, 3), dtype=np.float32))
    inner = rr.components.Position3DBatch(points).as_arrow_array()
    offsets = np.zeros(len(strips) + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    return pa.ListArray.from_arrays(pa.array(offsets), inner, type=dtype)


def quat_z(theta: float) -> list[float]:
    """xyzw quaternion of a yaw ``theta``."""
    return [0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta)]


def grid_image_rows(grid: OccupancyGrid) -> np.ndarray:
    """The grid's cells as Rerun image bytes: top image row = the grid's last (highest-y)
    row, so that with ``translation`` = the grid origin every cell is drawn where it is."""
    return np.ascontiguousarray(grid.data[::-1]).view(np.uint8)


def grid_map(grid: OccupancyGrid, z: float) -> dict[str, object]:
    """Keyword arguments of ``rr.GridMap`` (or its ``columns``) for one grid."""
    return {
        "data": grid_image_rows(grid).reshape(-1),
        "format": rr.components.ImageFormat(
            width=grid.width, height=grid.height, color_model="L", channel_datatype="U8"
        ),
        "cell_size": grid.resolution,
        "translation": [grid.origin.x, grid.origin.y, z],
        "quaternion": quat_z(grid.origin.theta),
    }


def obstacle_archetypes(
    obstacles: list[Obstacle], color: tuple[int, int, int], height: float
) -> tuple[rr.Boxes3D, rr.Cylinders3D]:
    """Boxes and cylinders standing on z = 0, ``height`` tall."""
    boxes = [o for o in obstacles if o.shape != "cylinder"]
    cyls = [o for o in obstacles if o.shape == "cylinder"]
    return (
        rr.Boxes3D(
            centers=[[o.pose.x, o.pose.y, 0.5 * height] for o in boxes],
            half_sizes=[[o.half_extents[0], o.half_extents[1], 0.5 * height] for o in boxes],
            quaternions=[quat_z(o.pose.theta) for o in boxes],
            colors=color,
            fill_mode="solid",
        ),
        rr.Cylinders3D(
            centers=[[o.pose.x, o.pose.y, 0.5 * height] for o in cyls],
            radii=[o.half_extents[0] for o in cyls],
            lengths=[height] * len(cyls),
            colors=color,
            fill_mode="solid",
        ),
    )


def scaled_field(vectors: np.ndarray, longest: float) -> np.ndarray:
    """DS field vectors scaled so the longest is ``longest`` metres (directions and ratios
    kept; a field of zeros stays zero)."""
    v = np.asarray(vectors, dtype=np.float64).reshape(-1, 2)
    if not len(v):
        return v
    top = float(np.max(np.hypot(v[:, 0], v[:, 1])))
    return v * (longest / top) if top > 0 else v


def scaled_fields(vectors: np.ndarray, sizes: np.ndarray, longest: float) -> np.ndarray:
    """``scaled_field`` of each field, all at once: ``vectors`` are the (K_i, 2) fields
    stacked, ``sizes`` their K_i."""
    v = np.asarray(vectors, dtype=np.float64).reshape(-1, 2)
    sizes = np.asarray(sizes, dtype=np.int64)
    if not len(v):
        return v.reshape(0, 2)
    norms = np.hypot(v[:, 0], v[:, 1])
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    nonempty = sizes > 0
    top = np.zeros(len(sizes))
    top[nonempty] = np.maximum.reduceat(norms, starts[nonempty])
    scale = np.divide(longest, top, out=np.ones_like(top), where=top > 0)
    return v * np.repeat(scale, sizes)[:, None]


__all__ = [
    "POSITION_QUANTUM_M",
    "equal_strips",
    "grid_image_rows",
    "grid_map",
    "obstacle_archetypes",
    "quantized",
    "quat_z",
    "ragged_strips",
    "scaled_field",
    "scaled_fields",
    "xyz",
]
