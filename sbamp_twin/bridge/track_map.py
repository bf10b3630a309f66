"""The track as a ``nav_msgs/OccupancyGrid`` for ``/map`` (what map_server serves on the car)."""

from __future__ import annotations

import numpy as np

from sbamp_twin.messages import Obstacle, OccupancyGrid, Pose2D

FREE, OCCUPIED = 0, 100


def _inside(obstacle: Obstacle, xy: np.ndarray) -> np.ndarray:
    """(N,) True where a point lies inside the obstacle's footprint."""
    d = xy - obstacle.pose.xy
    if obstacle.shape == "cylinder":
        return np.hypot(d[:, 0], d[:, 1]) <= obstacle.half_extents[0]
    c, s = np.cos(obstacle.pose.theta), np.sin(obstacle.pose.theta)
    lx, ly = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    hx, hy = obstacle.half_extents
    return (np.abs(lx) <= hx) & (np.abs(ly) <= hy)


def track_grid(
    walls: list[Obstacle],
    bounds: tuple[float, float, float, float],
    resolution: float = 0.05,
    stamp: float = 0.0,
) -> OccupancyGrid:
    """Cells whose centre lies inside a wall are occupied, the rest free."""
    xmin, ymin, xmax, ymax = bounds
    width = max(1, int(np.ceil((xmax - xmin) / resolution)))
    height = max(1, int(np.ceil((ymax - ymin) / resolution)))
    xs = xmin + (np.arange(width) + 0.5) * resolution
    ys = ymin + (np.arange(height) + 0.5) * resolution
    centres = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    free = np.ones(len(centres), dtype=bool)
    for wall in walls:
        free &= ~_inside(wall, centres)
    data = np.where(free, FREE, OCCUPIED).astype(np.int8).reshape(height, width)
    return OccupancyGrid(stamp=stamp, resolution=resolution, origin=Pose2D(xmin, ymin, 0.0),
                         data=data)
