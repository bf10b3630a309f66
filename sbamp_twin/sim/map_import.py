"""Import a ROS map_server map (``.yaml`` + ``.pgm``/``.png``) into a MuJoCo track world.

The conventions are map_server's (nav2_map_server ``map_io``), exactly:

- ``image`` is relative to the yaml's directory; ``resolution`` is metres per pixel;
  ``origin: [x, y, yaw]`` is the pose of the lower-left pixel's outer corner (the map is
  rotated by ``yaw`` about it); ``negate``, ``occupied_thresh`` and ``free_thresh`` are
  required; ``mode`` is ``trinary`` (default), ``scale`` or ``raw``.
- A pixel's shade is the mean of its colour channels in [0, 1] (in trinary mode the
  alpha channel, as opacity, joins the mean). p = 1 - shade, or p = shade if negate.
  Trinary: p > occupied_thresh -> 100, p < free_thresh -> 0, else -1. Scale: likewise,
  with a translucent pixel -> -1 and p in between -> rint(100 (p - free) / (occ - free)).
  Raw: round(255 shade) if in 0..100 else -1.
- Image row 0 is the top of the map (max y); grid row 0 here is the bottom (min y), as
  in nav_msgs/OccupancyGrid.

Occupied cells become few axis-aligned boxes (``merge_rectangles``), one geom each.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray
from PIL import Image, UnidentifiedImageError
from scipy import ndimage

from sbamp_twin.errors import MapImportError, UserInputError, yaml_problem
from sbamp_twin.messages import FloatArray, OccupancyGrid, Pose2D
from sbamp_twin.outputs import check_out_dir, write_text

MODES = ("trinary", "scale", "raw")
log = logging.getLogger(__name__)
ProgressFn = Callable[[str, float], None]  # (what, fraction 0..1 of that stage)

# An image larger than this is refused before it is decoded (a "decompression bomb" of a
# few kB can claim billions of pixels): 25 Mpx is a 250 m x 250 m map at 5 cm, ~6x the
# largest F1TENTH maps (Levine: 2048 x 2048), and its float arrays are ~200 MB each.
MAX_MAP_PIXELS = 25_000_000
RESOLUTION_RANGE = (1e-4, 10.0)  # m per pixel: a 0.1 mm scanner to a 10 m city block
MAX_MAP_EXTENT_M = 10_000.0  # a map wider than 10 km is a units mistake
WALL_HEIGHT_RANGE = (0.01, 10.0)  # m
# What setting up a run on a big map costs, measured on a 2-core machine (the physics and
# the lidar's scans do not grow with the map: walls are culled, the lidar ray-marches a
# field). MuJoCo compiles the full world once, in a time that grows with the square of the
# geom count (4,000 boxes 0.05 s, 16,000 0.7 s, 50,000 9 s); the lidar's wall field and the
# track checks grow with the map's area (a 75 m square map ~1 s, a 210 m one ~6 s).
COMPILE_S_PER_GEOM2 = 3.6e-9
SETUP_S_PER_M2 = 1.5e-4
SLOW_SETUP_S = 5.0  # warn about a map whose runs take longer than this to set up


def setup_estimate_s(n_geoms: int, area_m2: float) -> float:
    """About how long a run's setup takes on a world of ``n_geoms`` wall geoms spanning
    ``area_m2`` (its bounding box), before the first physics step."""
    return COMPILE_S_PER_GEOM2 * n_geoms**2 + SETUP_S_PER_M2 * area_m2


Rect = tuple[int, int, int, int]  # (row0, col0, row1, col1), half-open, grid rows (row 0 = min y)


@dataclass(frozen=True)
class MapServerMap:
    """A map as map_server would publish it. ``occupancy`` is int8 (height, width) with
    row 0 = the bottom row (min y): -1 unknown, 0 free, 100 occupied (1..99 in scale and
    raw modes)."""

    occupancy: NDArray[np.int8]
    resolution: float
    origin: Pose2D
    yaml_path: Path
    image_path: Path
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str = "trinary"

    @property
    def height(self) -> int:
        return int(self.occupancy.shape[0])

    @property
    def width(self) -> int:
        return int(self.occupancy.shape[1])

    def occupied_mask(self) -> NDArray[np.bool_]:
        """Cells that are walls: 100 in trinary/scale; above ``occupied_thresh`` in raw."""
        if self.mode == "raw":
            return self.occupancy > 100.0 * self.occupied_thresh
        return self.occupancy == 100

    def to_grid(self, stamp: float = 0.0) -> OccupancyGrid:
        """The map as an OccupancyGrid (origin yaw kept; sbamp-twin maps have yaw 0)."""
        return OccupancyGrid(stamp, self.resolution, self.origin, self.occupancy.copy())


@dataclass(frozen=True)
class ImportReport:
    """What ``import_map`` wrote."""

    yaml_path: Path
    out_xml: Path
    width: int  # cells
    height: int  # cells
    resolution: float
    occupied_cells: int
    dropped_cells: int  # occupied cells in specks smaller than min_cells, not written
    rectangles: int  # box geoms written
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax of the boxes (m)

    def summary(self) -> str:
        xmin, ymin, xmax, ymax = self.bounds
        return (
            f"{self.out_xml}: {self.rectangles} boxes from {self.occupied_cells} occupied "
            f"cells ({self.width}x{self.height} @ {self.resolution:g} m"
            + (f", {self.dropped_cells} speck cells dropped" if self.dropped_cells else "")
            + f"), walls x {xmin:.2f}..{xmax:.2f} m, y {ymin:.2f}..{ymax:.2f} m"
        )


# -- reading ----------------------------------------------------------------------------
def _field(doc: dict, key: str, yaml_path: Path) -> object:
    if key not in doc or doc[key] is None:
        raise MapImportError(f"{yaml_path}: missing field '{key}' (map_server requires it)")
    return doc[key]


def _as_number(value: object) -> float | None:
    """A finite number as map_server's yaml-cpp reads one, or None. yaml-cpp converts any
    scalar that spells a number (``5e-2``, ``'0.05'``); PyYAML's YAML 1.1 leaves ``5e-2``
    (no dot) a string, so strings are parsed here too."""
    if isinstance(value, bool):
        return None
    if isinstance(value, str):
        try:
            value = float(value.strip())
        except ValueError:
            return None
    if not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def _number(doc: dict, key: str, yaml_path: Path) -> float:
    value = _field(doc, key, yaml_path)
    number = _as_number(value)
    if number is None:
        raise MapImportError(f"{yaml_path}: field '{key}' must be a finite number, got {value!r}")
    return number


def read_map(yaml_path: str | Path) -> MapServerMap:
    """Read a map_server ``.yaml`` and its image into ROS occupancy values."""
    yaml_path = Path(yaml_path).expanduser()
    if not yaml_path.is_file():
        raise MapImportError(f"map yaml not found: {yaml_path}")
    try:
        doc = yaml.safe_load(yaml_path.read_text())
    except yaml.YAMLError as exc:
        raise MapImportError(f"{yaml_path}: not valid YAML: {yaml_problem(exc)}") from None
    if not isinstance(doc, dict):
        raise MapImportError(f"{yaml_path}: expected a mapping with image, resolution, origin...")

    image = _field(doc, "image", yaml_path)
    if not isinstance(image, str) or not image.strip():
        raise MapImportError(f"{yaml_path}: field 'image' must be a file name, got {image!r}")
    image_path = Path(image).expanduser()
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path
    if not image_path.is_file():
        raise MapImportError(f"{yaml_path}: field 'image': file not found: {image_path}")

    resolution = _number(doc, "resolution", yaml_path)
    lo, hi = RESOLUTION_RANGE
    if not lo <= resolution <= hi:
        raise MapImportError(f"{yaml_path}: field 'resolution' must be in {lo:g}..{hi:g} "
                             f"m/pixel, got {resolution:g}")
    raw_origin = _field(doc, "origin", yaml_path)
    parsed = ([_as_number(v) for v in raw_origin] if isinstance(raw_origin, list)
              and len(raw_origin) == 3 else [None])
    origin = [v for v in parsed if v is not None]
    if len(origin) != 3:
        raise MapImportError(f"{yaml_path}: field 'origin' must be [x, y, yaw] (finite "
                             f"numbers), got {raw_origin!r}")
    if max(abs(origin[0]), abs(origin[1])) > MAX_MAP_EXTENT_M:
        raise MapImportError(f"{yaml_path}: field 'origin' is more than "
                             f"{MAX_MAP_EXTENT_M:g} m from 0, got {raw_origin!r}")
    occ_th = _number(doc, "occupied_thresh", yaml_path)
    free_th = _number(doc, "free_thresh", yaml_path)
    if not 0.0 <= free_th < occ_th <= 1.0:
        raise MapImportError(
            f"{yaml_path}: fields 'free_thresh' ({free_th}) and 'occupied_thresh' ({occ_th}) "
            "must satisfy 0 <= free_thresh < occupied_thresh <= 1"
        )
    negate = _field(doc, "negate", yaml_path)
    if isinstance(negate, bool) or _as_number(negate) in (0.0, 1.0):
        negate = bool(negate) if isinstance(negate, bool) else _as_number(negate) == 1.0
    else:
        raise MapImportError(f"{yaml_path}: field 'negate' must be 0 or 1, got {negate!r}")
    mode = str(doc.get("mode", "trinary")).strip().lower()
    if mode not in MODES:
        raise MapImportError(f"{yaml_path}: field 'mode' must be one of {MODES}, got {mode!r}")

    width, height = image_size(image_path)
    if max(width, height) * resolution > MAX_MAP_EXTENT_M:
        raise MapImportError(
            f"{yaml_path}: field 'resolution': {width}x{height} pixels at {resolution:g} m "
            f"span {max(width, height) * resolution:.3g} m, more than {MAX_MAP_EXTENT_M:g} m")
    shade, opacity = read_image(image_path, with_alpha_in_mean=mode == "trinary")
    occupancy = _occupancy(shade, opacity, negate=negate, occ_th=occ_th, free_th=free_th,
                           mode=mode)
    return MapServerMap(
        occupancy=np.ascontiguousarray(occupancy[::-1]),  # image top row -> grid top row
        resolution=resolution,
        origin=Pose2D(float(origin[0]), float(origin[1]), float(origin[2])),
        yaml_path=yaml_path.resolve(),
        image_path=image_path.resolve(),
        negate=negate,
        occupied_thresh=occ_th,
        free_thresh=free_th,
        mode=mode,
    )


def _occupancy(shade: FloatArray, opacity: FloatArray | None, *, negate: bool, occ_th: float,
               free_th: float, mode: str) -> NDArray[np.int8]:
    p = shade if negate else 1.0 - shade
    out = np.full(shade.shape, -1, dtype=np.int8)
    if mode == "raw":
        v = np.round(shade * 255.0)
        ok = (v >= 0) & (v <= 100)
        out[ok] = v[ok].astype(np.int8)
        return out
    out[p < free_th] = 0
    out[p > occ_th] = 100
    if mode == "scale":
        mid = (p >= free_th) & (p <= occ_th)
        out[mid] = np.rint((p[mid] - free_th) / (occ_th - free_th) * 100.0).astype(np.int8)
        if opacity is not None:
            out[opacity < 1.0] = -1
    return out


def _netpbm_header(raw: bytes, path: Path) -> tuple[bytes, int, int, int, int]:
    """(magic, width, height, maxval, offset of the data) of a PGM, checked."""
    tokens: list[bytes] = []
    pos = 0
    # Header: magic, width, height, maxval, separated by whitespace, '#' comments allowed.
    while len(tokens) < 4:
        m = re.compile(rb"\s*(#[^\n]*\n\s*)*([^\s#]+)").match(raw, pos)
        if m is None:
            raise MapImportError(f"{path}: truncated PGM header")
        tokens.append(m.group(2))
        pos = m.end()
    magic = tokens[0]
    if magic not in (b"P2", b"P5"):
        raise MapImportError(f"{path}: unsupported netpbm type {magic!r} (expected P5 or P2 PGM)")
    try:
        width, height, maxval = (int(t) for t in tokens[1:])
    except ValueError:
        raise MapImportError(f"{path}: bad PGM header {tokens!r}") from None
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapImportError(f"{path}: bad PGM size {width}x{height} or maxval {maxval}")
    _check_pixels(path, width, height)
    return magic, width, height, maxval, pos


def _check_pixels(path: Path, width: int, height: int) -> None:
    if width * height > MAX_MAP_PIXELS:
        raise MapImportError(
            f"{path}: {width}x{height} pixels is more than {MAX_MAP_PIXELS:,} (a map this "
            "large, or a decompression bomb); crop or downsample it")


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) from the image's header, without decoding it (refuses bombs)."""
    try:
        with path.open("rb") as fh:
            head = fh.read(1 << 16)  # a PGM header with its comments
    except OSError as exc:
        raise MapImportError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if path.suffix.lower() in (".pgm", ".pnm") or head[:2] in (b"P2", b"P5"):
        _, width, height, _, _ = _netpbm_header(head, path)
        return width, height
    try:
        with Image.open(path) as img:  # reads the header only
            width, height = img.size
    except (UnidentifiedImageError, OSError, Image.DecompressionBombError) as exc:
        raise MapImportError(f"{path}: unsupported map image ({exc}); use .pgm or .png"
                             ) from None
    _check_pixels(path, width, height)
    return width, height


def _read_netpbm(path: Path) -> FloatArray:
    """Grey-level PGM, binary (P5, 8 or 16 bit big-endian) or plain (P2), as shade 0..1."""
    raw = path.read_bytes()
    magic, width, height, maxval, pos = _netpbm_header(raw, path)
    n = width * height
    if magic == b"P5":
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        data = raw[pos + 1: pos + 1 + n * dtype.itemsize]  # one whitespace byte after maxval
        if len(data) < n * dtype.itemsize:
            raise MapImportError(f"{path}: PGM data is shorter than {width}x{height} pixels")
        values = np.frombuffer(data, dtype=dtype).astype(np.float64)
    else:
        try:
            values = np.array(raw[pos:].split()[:n], dtype=np.float64)
        except ValueError:
            raise MapImportError(f"{path}: plain PGM (P2) data is not integers") from None
        if values.size < n:
            raise MapImportError(f"{path}: PGM data is shorter than {width}x{height} pixels")
    return (values / maxval).reshape(height, width)


def read_image(path: str | Path, *, with_alpha_in_mean: bool = True
               ) -> tuple[FloatArray, FloatArray | None]:
    """A map image as (shade 0..1 per pixel, opacity 0..1 or None), image row 0 on top."""
    path = Path(path)
    with path.open("rb") as fh:
        magic = fh.read(2)
    if path.suffix.lower() in (".pgm", ".pnm") or magic in (b"P2", b"P5"):
        return _read_netpbm(path), None
    try:
        with Image.open(path) as opened:
            _check_pixels(path, *opened.size)
            opened.load()
            img: Image.Image = opened
            if img.mode == "P":
                img = img.convert("RGBA" if "transparency" in img.info else "RGB")
            elif img.mode in ("1", "CMYK", "YCbCr", "HSV", "LAB"):
                img = img.convert("RGB" if img.mode != "1" else "L")
            arr = np.asarray(img)
            mode = img.mode
    except (UnidentifiedImageError, OSError, Image.DecompressionBombError, ValueError) as exc:
        raise MapImportError(f"{path}: unsupported map image ({exc}); use .pgm or .png"
                             ) from None
    if mode.startswith("I") or mode == "F":  # 16/32-bit grey
        scale = 65535.0 if mode.startswith("I;16") or arr.max(initial=0) > 255 else 255.0
        return np.clip(arr.astype(np.float64) / scale, 0.0, 1.0), None
    arr = arr.astype(np.float64) / 255.0
    if arr.ndim == 2:
        return arr, None
    has_alpha = mode in ("LA", "RGBA", "La", "RGBa")
    colour = arr[..., :-1] if has_alpha else arr
    if colour.shape[-1] == 1:
        colour = np.repeat(colour, 3, axis=-1)  # grey counts as R = G = B in the mean
    opacity = arr[..., -1] if has_alpha else None
    if opacity is not None and with_alpha_in_mean:
        shade = (colour.sum(axis=-1) + opacity) / (colour.shape[-1] + 1)
    else:
        shade = colour.mean(axis=-1)
    return shade, opacity


# -- merging ----------------------------------------------------------------------------
def _merge_row_runs(mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Maximal horizontal runs of each row, stacked with identical runs of the rows
    above: exact, non-overlapping rectangles, O(cells) and vectorised."""
    h, w = mask.shape
    padded = np.zeros((h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    d = np.diff(padded, axis=1)
    rows, c0 = np.nonzero(d == 1)  # row-major order: runs pair up with their ends
    _, c1 = np.nonzero(d == -1)
    if rows.size == 0:
        return np.zeros((0, 4), dtype=np.int64)
    order = np.lexsort((rows, c1, c0))
    rows, c0, c1 = rows[order], c0[order], c1[order]
    new = np.ones(rows.size, dtype=bool)
    new[1:] = (c0[1:] != c0[:-1]) | (c1[1:] != c1[:-1]) | (rows[1:] != rows[:-1] + 1)
    start = np.flatnonzero(new)
    end = np.append(start[1:], rows.size) - 1
    return np.column_stack((rows[start], c0[start], rows[end] + 1, c1[start])).astype(np.int64)


def _grow_and_prune(mask: NDArray[np.bool_], rects: NDArray[np.int64],
                    progress: ProgressFn | None = None) -> NDArray[np.int64]:
    """Grow each rectangle over occupied cells (overlap allowed), then drop those the
    others already cover: crossing walls become one box each instead of pieces."""
    h, w = mask.shape
    sat = np.zeros((h + 1, w + 1), dtype=np.int64)  # summed-area table: O(1) block sums
    sat[1:, 1:] = mask.cumsum(axis=0).cumsum(axis=1)

    def full(r0: int, c0: int, r1: int, c1: int) -> bool:
        return bool(sat[r1, c1] - sat[r0, c1] - sat[r1, c0] + sat[r0, c0] == (r1 - r0) * (c1 - c0))

    grown = []
    every = max(1, len(rects) // 100)
    for i, (r0, c0, r1, c1) in enumerate(rects.tolist()):
        if progress is not None and i % every == 0:
            progress("merging walls", i / len(rects))
        while r0 > 0 and full(r0 - 1, c0, r0, c1):
            r0 -= 1
        while r1 < h and full(r1, c0, r1 + 1, c1):
            r1 += 1
        while c0 > 0 and full(r0, c0 - 1, r1, c0):
            c0 -= 1
        while c1 < w and full(r0, c1, r1, c1 + 1):
            c1 += 1
        grown.append((r0, c0, r1, c1))
    grown = sorted(set(grown), key=lambda r: (r[2] - r[0]) * (r[3] - r[1]))
    count = np.zeros((h, w), dtype=np.int32)
    for r0, c0, r1, c1 in grown:
        count[r0:r1, c0:c1] += 1
    kept = []
    for r0, c0, r1, c1 in grown:  # smallest first: the likeliest to be redundant
        block = count[r0:r1, c0:c1]
        if block.min() >= 2:
            block -= 1
        else:
            kept.append((r0, c0, r1, c1))
    return np.asarray(kept, dtype=np.int64).reshape(-1, 4)


def merge_rectangles(mask: NDArray[np.bool_], *, overlap: bool = True,
                     progress: ProgressFn | None = None) -> list[Rect]:
    """Cover the True cells of a 2-D mask exactly (union == mask) with few rectangles.

    Returns ``(row0, col0, row1, col1)`` half-open. Maximal runs are stacked along rows
    and along columns, and the smaller cover is kept (a filled block is one rectangle).
    With ``overlap`` (fine for geoms) each rectangle then grows over occupied cells and
    redundant ones are dropped, so a room whose walls cross is four boxes; without it the
    rectangles are disjoint.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise MapImportError(f"merge_rectangles needs a 2-D mask, got shape {mask.shape}")
    by_rows = _merge_row_runs(mask)
    by_cols = _merge_row_runs(mask.T)[:, [1, 0, 3, 2]]
    best = by_rows if len(by_rows) <= len(by_cols) else by_cols
    if overlap and len(best) > 1:
        best = _grow_and_prune(mask, best, progress)
    return [(int(r0), int(c0), int(r1), int(c1)) for r0, c0, r1, c1 in best]


def drop_specks(mask: NDArray[np.bool_], min_cells: int) -> NDArray[np.bool_]:
    """Remove 8-connected groups of fewer than ``min_cells`` occupied cells (scan noise)."""
    if min_cells <= 1:
        return mask
    labels, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return mask
    sizes = np.bincount(labels.ravel())
    keep = sizes >= min_cells
    keep[0] = False
    return keep[labels]


# -- writing ----------------------------------------------------------------------------
def _f(v: float) -> str:
    s = f"{v:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def check_import_options(wall_height: float, min_cells: int) -> None:
    """The options of an import, checked before any work (the CLI's --wall-height and
    --min-cells)."""
    lo, hi = WALL_HEIGHT_RANGE
    if isinstance(wall_height, bool) or not (isinstance(wall_height, int | float)
                                             and lo <= wall_height <= hi):
        raise MapImportError(f"--wall-height must be a number in {lo:g}..{hi:g} m, got "
                             f"{wall_height!r}")
    if isinstance(min_cells, bool) or not isinstance(min_cells, int) or min_cells < 1:
        raise MapImportError(f"--min-cells must be a whole number >= 1, got {min_cells!r}")


def write_world(m: MapServerMap, out_xml: str | Path, *, wall_height: float = 0.3,
                min_cells: int = 1, progress: ProgressFn | None = None) -> ImportReport:
    """Write the map's occupied cells as a MuJoCo world following the track contract
    (atomically: an earlier world at ``out_xml`` stays whole if this fails)."""
    check_import_options(wall_height, min_cells)
    out_xml = Path(out_xml)
    occupied = m.occupied_mask()
    if progress is not None:
        progress("dropping specks", 0.0)
    kept = drop_specks(occupied, min_cells)
    rects = merge_rectangles(kept, progress=progress)
    area = m.width * m.height * m.resolution**2
    if (setup := setup_estimate_s(len(rects), area)) > SLOW_SETUP_S:
        log.warning(
            "%s: %s wall boxes over %.0f m x %.0f m: every run on this map takes about %.0f s "
            "to set up (the lidar's wall field and the track checks grow with the map's "
            "area, MuJoCo's compile with the square of the box count); a cropped map or a "
            "larger --min-cells sets up faster", m.yaml_path.name, f"{len(rects):,}",
            m.width * m.resolution, m.height * m.resolution, setup)
    if progress is not None:
        progress("writing the world", 1.0)
    res, o = m.resolution, m.origin
    hz = 0.5 * wall_height
    yaw_attr = f' euler="0 0 {_f(o.theta)}"' if o.theta != 0.0 else ""
    if rects:
        r = np.asarray(rects, dtype=np.float64)
        # Columns are x, rows are y in the map's own (origin) frame.
        local_c = 0.5 * res * np.column_stack((r[:, 1] + r[:, 3], r[:, 0] + r[:, 2]))
        centres = o.transform_points(local_c)
        half = 0.5 * res * np.column_stack((r[:, 3] - r[:, 1], r[:, 2] - r[:, 0]))
        corners = np.vstack([o.transform_points(local_c + sx * half * [1, sy])
                             for sx in (-1, 1) for sy in (-1, 1)])
        lo, hi = corners.min(axis=0), corners.max(axis=0)
    else:
        centres = half = np.zeros((0, 2))
        lo = hi = o.xy
    map_c = o.transform_points(np.array([[0.5 * m.width * res, 0.5 * m.height * res]]))[0]
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", out_xml.stem) or "imported_map"
    lines = [
        f'<mujoco model="{name}">',
        f"  <!-- Imported from the ROS map {m.yaml_path.name} by sbamp_twin.sim.map_import:",
        f"       {m.width}x{m.height} cells at {res:g} m,"
        f" origin {_f(o.x)} {_f(o.y)} {_f(o.theta)},",
        f"       {int(occupied.sum())} occupied cells as {len(rects)} boxes (group 0). -->",
        '  <compiler angle="radian"/>',
        "  <asset>",
        '    <material name="wall_mat" rgba="0.82 0.80 0.74 1"/>',
        "  </asset>",
        "  <worldbody>",
        '    <light name="sun" directional="true" pos="0 0 10" dir="0 0 -1"/>',
        f'    <geom name="floor" type="plane" pos="{_f(map_c[0])} {_f(map_c[1])} 0"'
        f' size="{_f(0.5 * m.width * res + 1.0)} {_f(0.5 * m.height * res + 1.0)} 0.05"'
        f'{yaw_attr} group="1" contype="1" conaffinity="3" friction="1 0.005 0.0001"'
        ' rgba="0.5 0.5 0.5 1"/>',
    ]
    for i, ((cx, cy), (hx, hy)) in enumerate(zip(centres, half, strict=True)):
        lines.append(
            f'    <geom name="wall_{i:05d}" type="box" pos="{_f(cx)} {_f(cy)} {_f(hz)}"'
            f' size="{_f(hx)} {_f(hy)} {_f(hz)}"{yaw_attr} group="0" contype="1"'
            ' conaffinity="3" material="wall_mat"/>'
        )
    lines += ["  </worldbody>", "</mujoco>", ""]
    try:
        if out_xml.is_dir():
            raise MapImportError(f"--out {out_xml}: is a directory; name the .xml to write")
        out_xml.parent.mkdir(parents=True, exist_ok=True)
        write_text(out_xml, "\n".join(lines))
    except OSError as exc:
        raise MapImportError(f"cannot write {out_xml}: {exc.strerror or exc}") from None
    return ImportReport(
        yaml_path=m.yaml_path,
        out_xml=out_xml,
        width=m.width,
        height=m.height,
        resolution=res,
        occupied_cells=int(occupied.sum()),
        dropped_cells=int(occupied.sum() - kept.sum()),
        rectangles=len(rects),
        bounds=(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
    )


def import_map(yaml_path: str | Path, out_xml: str | Path, *, wall_height: float = 0.3,
               min_cells: int = 1, progress: ProgressFn | None = None) -> ImportReport:
    """Read a map_server map and write it as a MuJoCo track world (``sbamp-twin import-map``).

    ``min_cells`` > 1 drops isolated specks of fewer occupied cells (fewer boxes, faster
    ray casting on noisy scans). ``progress(what, fraction)`` follows the slow stages.
    """
    check_import_options(wall_height, min_cells)
    check_out_xml(out_xml)
    if progress is not None:
        progress("reading the map", 0.0)
    return write_world(read_map(yaml_path), out_xml, wall_height=wall_height,
                       min_cells=min_cells, progress=progress)


def check_out_xml(out_xml: str | Path) -> None:
    """The world file to write must be a .xml whose directory can exist."""
    out_xml = Path(out_xml)
    if out_xml.suffix.lower() != ".xml":
        raise MapImportError(f"--out {out_xml}: name a .xml file (the MuJoCo world)")
    if out_xml.is_dir():
        raise MapImportError(f"--out {out_xml}: is a directory; name the .xml to write")
    try:
        check_out_dir(out_xml.parent)
    except UserInputError as exc:
        raise MapImportError(str(exc)) from None
