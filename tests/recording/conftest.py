"""A small synthetic run stream shared by the recorder tests (seeded, a few sim seconds)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import numpy as np
import pytest

from sbamp_twin.messages import (
    ControllerState,
    DriveCommand,
    Obstacle,
    OccupancyGrid,
    Odometry,
    Path,
    PlanResult,
    Pose2D,
    Scan,
    Twist2D,
    Waypoint,
)
from sbamp_twin.params import F1TENTH
from sbamp_twin.recording.base import Recorder, StaticScene


def corridor_scene() -> StaticScene:
    walls = [
        Obstacle("left", "box", Pose2D(5.0, 1.0, 0.0), (5.0, 0.05)),
        Obstacle("right", "box", Pose2D(5.0, -1.0, 0.0), (5.0, 0.05)),
        Obstacle("post", "cylinder", Pose2D(8.0, 0.5, 0.0), (0.1, 0.1)),
    ]
    centerline = np.column_stack((np.linspace(0.0, 10.0, 21), np.zeros(21)))
    return StaticScene("corridor", walls, centerline, False, F1TENTH, (-1.0, -2.0, 11.0, 2.0))


def make_scan(t: float, rng: np.random.Generator) -> Scan:
    ranges = rng.uniform(0.2, 10.0, 812).astype(np.float32)
    ranges[::97] = np.inf  # no return (REP 117)
    return Scan(t, -2.35619, 4.71239 / 811, 0.05, 25.0, ranges, scan_time=1 / 15)


def log_frames(rec: Recorder, steps: int, rng: np.random.Generator) -> Counter[str]:
    """Log ``steps`` control ticks of 10 ms; returns how many of each message were logged.

    Rates: truth/odometry 100 Hz, commands every tick, scans every 7th tick (~15 Hz),
    grids, waypoints and plans every 25th, one event and one obstacle update.
    """
    counts: Counter[str] = Counter()
    grid = np.full((40, 120), -1, dtype=np.int8)
    for k in range(steps):
        t = 0.01 * k
        rec.set_time(t, 10 * k)
        pose = Pose2D(0.5 * t, 0.1 * np.sin(t), 0.05 * np.cos(t))
        rec.log_truth(pose, 0.5, 0.05)
        rec.log_odometry(Odometry(t, pose, Twist2D(0.5, 0.0, 0.02)))
        counts["odom"] += 1
        if k % 7 == 0:
            rec.log_scan(make_scan(t, rng), pose.compose(Pose2D(F1TENTH.lidar_x, 0.0, 0.0)))
            counts["scan"] += 1
        state = ControllerState(
            t,
            "sbamp",
            True,
            attractor=np.array([pose.x + 1.0, 0.0]),
            segment=np.array([[pose.x, 0.0], [pose.x + 2.0, 0.0]]),
            lyapunov=1.0 / (1.0 + t),
            field_points=rng.random((9, 2)),
            field_vectors=rng.random((9, 2)),
        )
        rec.log_command(DriveCommand(t, 0.5, 0.05), state)
        counts["drive"] += 1
        if k % 25 == 0:
            grid[rng.integers(0, 40), rng.integers(0, 120)] = 100
            grid[:, k % 120] = 0
            rec.log_grid(OccupancyGrid(t, 0.1, Pose2D(-1.0, -2.0, 0.0), grid.copy()))
            rec.log_waypoint(Waypoint(t, pose.x + 2.0, 0.0, k))
            pts = np.column_stack((np.linspace(pose.x, pose.x + 2.0, 6), np.zeros(6)))
            rec.log_plan(
                PlanResult(
                    t, "solved", Path(t, pts), pts[-1], 50, 120, 0.004, 2.0, rng.random((30, 2, 2))
                )
            )
            rec.log_scalars({"planner/solution_rate": 0.9, "clearance": 0.3 + 0.01 * k})
            counts["grid"] += 1
            counts["plan"] += 1
        if k == steps // 2:
            rec.log_event("disturbance", "lateral push 2 N for 0.1 s")
            rec.log_obstacles([Obstacle("box1", "box", Pose2D(6.0, 0.2, 0.3), (0.2, 0.1))])
            counts["event"] += 1
    return counts


@pytest.fixture
def scene() -> StaticScene:
    return corridor_scene()


@pytest.fixture
def frames() -> Callable[[Recorder, int, np.random.Generator], Counter[str]]:
    """``frames(rec, steps, rng)`` logs a synthetic run stream (see ``log_frames``)."""
    return log_frames


@pytest.fixture
def scan_factory() -> Callable[[float, np.random.Generator], Scan]:
    return make_scan
