"""A generated race-like map: what users bring from f1tenth_racetracks, made here.

A closed circuit whose radius wobbles with a few harmonics (long straights, hairpins,
S-bends), drawn as a map_server map (pgm + yaml, 5 cm cells, thin walls on both sides,
unknown space outside), imported with ``import_map`` like any user's map, with a
racetracks-format centerline CSV beside the world so a scenario can drive it by path.
At the default size it imports to ~4,000 wall boxes (Spielberg's imported map: ~3,800).

    python benchmarks/race_map.py OUT_DIR        # writes race.{pgm,yaml,xml,csv}
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from sbamp_twin.sim.map_import import import_map

# (harmonic, relative amplitude, phase) of the radius: an F1-like, non-symmetric outline
_HARMONICS = ((2, 0.22, 0.3), (3, 0.12, 1.9), (5, 0.06, 0.7), (7, 0.025, 2.6))


def centerline(r0: float = 34.0, n: int = 2400) -> np.ndarray:
    """(n, 2) points of the closed circuit's centerline, counter-clockwise."""
    phi = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    r = r0 * (1.0 + sum(a * np.cos(k * phi + p) for k, a, p in _HARMONICS))
    return np.column_stack((r * np.cos(phi), r * np.sin(phi)))


def race_map(directory: Path, r0: float = 34.0, half_width: float = 1.4,
             wall: float = 0.15, res: float = 0.05) -> Path:
    """Write the map (pgm + yaml), import it and put the centerline CSV beside the world;
    returns the world XML."""
    directory.mkdir(parents=True, exist_ok=True)
    line = centerline(r0)
    lo = line.min(axis=0) - half_width - wall - 1.0
    hi = line.max(axis=0) + half_width + wall + 1.0
    w, h = np.ceil((hi - lo) / res).astype(int)
    dense = centerline(r0, n=20000)  # the distance to the line, to well under a cell
    xs = lo[0] + (np.arange(w) + 0.5) * res
    ys = hi[1] - (np.arange(h) + 0.5) * res  # image row 0 is the top (map_server)
    gx, gy = np.meshgrid(xs, ys)
    d, _ = cKDTree(dense).query(np.column_stack((gx.ravel(), gy.ravel())))
    d = d.reshape(h, w)
    img = np.full((h, w), 205, dtype=np.uint8)  # unknown
    img[d < half_width] = 254  # free
    img[(d >= half_width) & (d < half_width + wall)] = 0  # walls
    (directory / "race.pgm").write_bytes(b"P5\n%d %d\n255\n" % (w, h) + img.tobytes())
    origin_y = hi[1] - h * res
    (directory / "race.yaml").write_text(
        f"image: race.pgm\nresolution: {res}\norigin: [{lo[0]:.6f}, {origin_y:.6f}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    xml = import_map(directory / "race.yaml", directory / "race.xml").out_xml
    rows = "\n".join(f"{x:.4f},{y:.4f},{half_width:.4f},{half_width:.4f}"
                     for x, y in line[::8])  # every ~0.5 m
    (directory / "race.csv").write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n"
                                        + rows + "\n")
    return Path(xml)


if __name__ == "__main__":
    out = race_map(Path(sys.argv[1] if len(sys.argv) > 1 else "race_map"))
    print(out)
