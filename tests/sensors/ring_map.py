"""A ring hallway with curved walls as a map_server map: the big imported map of the
lidar and wall-culling tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

RES = 0.05  # m per map cell
R_MID, HALF_WIDTH, WALL = 4.0, 0.8, 0.15  # ring hallway: centre radius, half width, wall


def ring_map(directory: Path, yaw: float = 0.0, r_mid: float = R_MID) -> Path:
    """A ring-shaped hallway rasterised into a map_server pgm + yaml (curved walls; centre
    radius ``r_mid``: 4 m gives ~300 boxes, 40 m ~3,900 as on a real race track)."""
    size = 2.0 * (r_mid + HALF_WIDTH + WALL + 0.5)
    n = round(size / RES)
    c = (np.arange(n) + 0.5) * RES - 0.5 * size
    x, y = np.meshgrid(c, c[::-1])  # image row 0 is the top of the map
    r = np.hypot(x, y)
    inner = (r > r_mid - HALF_WIDTH - WALL) & (r < r_mid - HALF_WIDTH)
    outer = (r > r_mid + HALF_WIDTH) & (r < r_mid + HALF_WIDTH + WALL)
    img = np.where(inner | outer, 0, 254).astype(np.uint8)
    (directory / "ring.pgm").write_bytes(b"P5\n%d %d\n255\n" % (n, n) + img.tobytes())
    (directory / "ring.yaml").write_text(
        f"image: ring.pgm\nresolution: {RES}\norigin: [{-0.5 * size}, {-0.5 * size}, {yaw}]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return directory / "ring.yaml"
