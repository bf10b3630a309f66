"""Synthetic maps and scans shared by the planning tests."""

from __future__ import annotations

import numpy as np

from sbamp_twin.messages import OccupancyGrid, Pose2D, Scan

RES = 0.05


def box_grid(width_m: float, height_m: float, boxes=(), border: bool = True) -> OccupancyGrid:
    """A free rectangle with optional border walls and occupied boxes (x0, y0, x1, y1)."""
    w, h = round(width_m / RES), round(height_m / RES)
    d = np.zeros((h, w), dtype=np.int8)
    if border:
        d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    for x0, y0, x1, y1 in boxes:
        d[round(y0 / RES) : round(y1 / RES), round(x0 / RES) : round(x1 / RES)] = 100
    return OccupancyGrid(0.0, RES, Pose2D(0.0, 0.0, 0.0), d)


def corridor_scan(pose: Pose2D, y_walls=(-1.0, 1.0), box=None, n: int = 812) -> Scan:
    """An exact scan of two infinite walls y = y_walls (and an optional axis-aligned box)."""
    amin, inc = -np.deg2rad(135.0), np.deg2rad(270.0) / (n - 1)
    a = pose.theta + amin + inc * np.arange(n)
    dx, dy = np.cos(a), np.sin(a)
    r = np.full(n, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for yw in y_walls:
            t = (yw - pose.y) / dy
            r = np.where((t > 0) & (t < r), t, r)
        if box is not None:
            x0, y0, x1, y1 = box
            for xs in (x0, x1):
                t = (xs - pose.x) / dx
                yy = pose.y + t * dy
                r = np.where((t > 0) & (t < r) & (yy >= y0) & (yy <= y1), t, r)
            for ys in (y0, y1):
                t = (ys - pose.y) / dy
                xx = pose.x + t * dx
                r = np.where((t > 0) & (t < r) & (xx >= x0) & (xx <= x1), t, r)
    r[r > 25.0] = np.inf
    return Scan(0.0, amin, inc, 0.05, 25.0, r.astype(np.float32))
