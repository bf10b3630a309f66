"""The track as the /map occupancy grid."""

from __future__ import annotations

import numpy as np

from sbamp_twin.bridge.track_map import track_grid
from sbamp_twin.messages import Obstacle, Pose2D


def test_cells_inside_walls_are_occupied_and_the_rest_free() -> None:
    walls = [Obstacle("wall", "box", Pose2D(1.0, 0.5, 0.0), (1.0, 0.1)),
             Obstacle("post", "cylinder", Pose2D(0.5, -0.5, 0.0), (0.2, 0.2))]
    grid = track_grid(walls, (0.0, -1.0, 2.0, 1.0), resolution=0.05)
    assert (grid.height, grid.width) == (40, 40)
    occupied = {(r, c) for r, c in zip(*np.nonzero(grid.data == 100), strict=True)}
    def cell(x: float, y: float) -> tuple[int, int]:
        return int((y + 1.0) / 0.05), int(x / 0.05)
    assert cell(1.0, 0.5) in occupied and cell(0.5, -0.5) in occupied
    assert cell(1.5, -0.5) not in occupied and cell(0.1, 0.1) not in occupied
    assert set(np.unique(grid.data)) == {0, 100}
