"""Generate ``office_floor``: a map_server map (yaml + pgm) shaped like a real SLAM map.

There is no network here to fetch a real F1TENTH map, so this script draws one with the
features real hallway maps have and the project's own tracks do not: corridors whose
width varies (1.7-2.6 m), a diagonal hallway and a rounded corner (walls that are not
axis-aligned, so the import makes many boxes), door recesses, clutter along the walls
(bins, a bench, pillars), ragged wall edges and unknown space outside the walls, at
map_saver's 0.05 m per pixel with its shades (0 occupied, 254 free, 205 unknown).

    python models/maps/generate_office_floor.py
    sbamp-twin import-map models/maps/office_floor.yaml --out models/tracks/office_floor.xml

The first writes ``models/maps/office_floor.{pgm,yaml}`` and the centerline
``models/tracks/office_floor.csv`` (free widths measured on the image); the second turns
the map into a MuJoCo world, so scenarios can use ``track: office_floor``. Deterministic:
the same files every run (a fixed seed for the ragged edges).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

RES = 0.05  # m per pixel (map_saver's default)
ORIGIN = (-2.0, -2.0)  # m, the lower-left pixel's corner
SIZE = (34.0, 22.0)  # m, width x height of the image
WALL_M = 0.20  # thickness of the occupied band around the free space
OCC, FREE, UNKNOWN = 0, 254, 205

# The loop's centerline corners (m) and the corridor half-width at each (linear between).
LOOP = np.array([
    [2.0, 2.0], [14.0, 2.0], [20.0, 2.4], [27.5, 2.4], [27.5, 9.0],  # long bottom hall
    [23.0, 13.5], [23.0, 17.0], [12.0, 17.0], [6.0, 17.0], [2.0, 17.0],  # diagonal, top
    [2.0, 9.5],
])
HALF_WIDTH = np.array([1.0, 1.05, 0.9, 1.1, 1.0, 0.95, 1.0, 1.3, 0.9, 1.1, 0.95])
ROUNDED = {4: 2.0, 9: 1.5}  # corner index -> fillet radius (m)

# Door recesses (free) and clutter (occupied), rectangles x0, y0, x1, y1 in m.
RECESSES = [(6.0, 0.6, 7.2, 1.2), (10.5, 2.9, 11.6, 3.6), (16.5, 3.2, 17.5, 3.9),
            (28.3, 4.5, 29.0, 5.6), (17.0, 17.9, 18.2, 18.6), (0.5, 12.0, 1.2, 13.2)]
CLUTTER = [(8.6, 2.65, 9.1, 3.05), (22.0, 1.35, 23.2, 1.7), (26.75, 7.0, 27.15, 7.4),
           (14.0, 16.0, 14.4, 16.4), (9.0, 17.85, 10.5, 18.2), (2.65, 5.0, 3.0, 5.4),
           (1.05, 14.5, 1.4, 14.85)]


def fillet(points: np.ndarray, widths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Replace the corners in ``ROUNDED`` by circular arcs; the loop is closed."""
    out_p, out_w = [], []
    n = len(points)
    for i in range(n):
        p, w = points[i], widths[i]
        if i not in ROUNDED:
            out_p.append(p)
            out_w.append(w)
            continue
        a, b = points[i - 1], points[(i + 1) % n]
        u, v = (a - p) / np.linalg.norm(a - p), (b - p) / np.linalg.norm(b - p)
        half = 0.5 * math.acos(float(np.clip(u @ v, -1.0, 1.0)))
        r = ROUNDED[i]
        d = r / math.tan(half)
        bis = (u + v) / np.linalg.norm(u + v)
        centre = p + bis * (r / math.sin(half))
        p0, p1 = p + u * d, p + v * d
        a0 = math.atan2(*(p0 - centre)[::-1])
        a1 = math.atan2(*(p1 - centre)[::-1])
        sweep = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi
        for k in range(13):
            ang = a0 + sweep * k / 12
            out_p.append(centre + r * np.array([math.cos(ang), math.sin(ang)]))
            out_w.append(w)
    return np.array(out_p), np.array(out_w)


def resample(points: np.ndarray, widths: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    closed = np.vstack([points, points[:1]])
    wc = np.append(widths, widths[0])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    q = np.arange(0.0, s[-1] - 0.5 * step, step)
    return (np.column_stack((np.interp(q, s, closed[:, 0]), np.interp(q, s, closed[:, 1]))),
            np.interp(q, s, wc))


def rasterize() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The image (row 0 = top) and the dense centerline with its half-widths."""
    pts, hw = fillet(LOOP, HALF_WIDTH)
    line, line_hw = resample(pts, hw, 0.05)
    w, h = round(SIZE[0] / RES), round(SIZE[1] / RES)
    xs = ORIGIN[0] + (np.arange(w) + 0.5) * RES
    ys = ORIGIN[1] + (np.arange(h) + 0.5) * RES
    gx, gy = np.meshgrid(xs, ys)  # grid row 0 = min y
    free = np.zeros((h, w), dtype=bool)
    for (px, py), r in zip(line, line_hw, strict=True):
        c0, c1 = int((px - r - ORIGIN[0]) / RES), int((px + r - ORIGIN[0]) / RES) + 2
        r0, r1 = int((py - r - ORIGIN[1]) / RES), int((py + r - ORIGIN[1]) / RES) + 2
        sub = (gx[r0:r1, c0:c1] - px) ** 2 + (gy[r0:r1, c0:c1] - py) ** 2 <= r * r
        free[r0:r1, c0:c1] |= sub
    for x0, y0, x1, y1 in RECESSES:
        free |= (gx >= x0) & (gx < x1) & (gy >= y0) & (gy < y1)
    # Walls: a band around the free space; ragged edges: a few free pixels at the wall
    # face turn occupied (bumps of 1-2 pixels), as scan noise leaves them in SLAM maps.
    from scipy.ndimage import binary_dilation

    band = round(WALL_M / RES)
    wall = binary_dilation(free, iterations=band) & ~free
    edge = binary_dilation(wall, iterations=1) & free
    rng = np.random.default_rng(7)
    er, ec = np.nonzero(edge)
    pick = rng.choice(len(er), size=len(er) // 40, replace=False)
    bumps = np.zeros_like(free)
    bumps[er[pick], ec[pick]] = True
    occupied = wall | bumps
    for x0, y0, x1, y1 in CLUTTER:
        occupied |= (gx >= x0) & (gx < x1) & (gy >= y0) & (gy < y1)
    img = np.full((h, w), UNKNOWN, dtype=np.uint8)
    img[free] = FREE
    img[occupied] = OCC
    return img[::-1], line, line_hw


def widths_on_image(img_top: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Free width to the right and left of each centerline point, marched on the image."""
    grid = img_top[::-1]
    h, w = grid.shape
    nxt = np.roll(line, -1, axis=0)
    prv = np.roll(line, 1, axis=0)
    tang = nxt - prv
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    left = np.column_stack((-tang[:, 1], tang[:, 0]))
    out = []
    for sign in (-1.0, 1.0):
        dist = np.zeros(len(line))
        for i, (p, n) in enumerate(zip(line, left * sign, strict=True)):
            d = 0.0
            while d < 5.0:
                x, y = p + n * (d + 0.025)
                c, r = int((x - ORIGIN[0]) / RES), int((y - ORIGIN[1]) / RES)
                if not (0 <= r < h and 0 <= c < w) or grid[r, c] != FREE:
                    break
                d += 0.025
            dist[i] = d
        out.append(dist)
    return out[0], out[1]


def main() -> None:
    here = Path(__file__).resolve().parent
    img = rasterize()[0]
    (here / "office_floor.pgm").write_bytes(
        f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode() + img.tobytes())
    (here / "office_floor.yaml").write_text(
        "image: office_floor.pgm\n"
        f"resolution: {RES}\n"
        f"origin: [{ORIGIN[0]}, {ORIGIN[1]}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n")
    pts, _ = resample(*fillet(LOOP, HALF_WIDTH), 0.1)
    w_right, w_left = widths_on_image(img, pts)
    rows = "\n".join(f"{x:.4f},{y:.4f},{r:.4f},{le:.4f}"
                     for (x, y), r, le in zip(pts, w_right, w_left, strict=True))
    csv = here.parent / "tracks" / "office_floor.csv"
    csv.write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n" + rows + "\n")
    print(f"wrote {here / 'office_floor.yaml'} ({img.shape[1]}x{img.shape[0]} px) and {csv}")


if __name__ == "__main__":
    main()
