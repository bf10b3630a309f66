"""Analytic FreeSpace fakes and a kinematic bicycle simulation for controller tests."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sbamp_twin.messages import DriveCommand, Odometry, Path, PlanResult, Pose2D, Twist2D
from sbamp_twin.params import F1TENTH, CarParams


class EmptyPlane:
    """Everything is free, walls are far away."""

    def points_free(self, xy):
        return np.ones(np.atleast_2d(xy).shape[0], dtype=bool)

    def segment_free(self, a, b):
        return True

    def clearance(self, xy):
        return np.full(np.atleast_2d(xy).shape[0], 100.0)


@dataclass
class BoxWorld:
    """The inside of an axis-aligned box closed on all sides, with optional rectangular
    obstacles (xmin, ymin, xmax, ymax) inside; ``inflate`` is the grid inflation radius."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float
    obstacles: list[tuple[float, float, float, float]] = field(default_factory=list)
    inflate: float = 0.2

    def clearance(self, xy):
        p = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        d = np.minimum.reduce(
            [p[:, 0] - self.xmin, self.xmax - p[:, 0], p[:, 1] - self.ymin, self.ymax - p[:, 1]]
        )
        d = np.maximum(d, 0.0)
        for x0, y0, x1, y1 in self.obstacles:
            dx = np.maximum.reduce([x0 - p[:, 0], np.zeros(len(p)), p[:, 0] - x1])
            dy = np.maximum.reduce([y0 - p[:, 1], np.zeros(len(p)), p[:, 1] - y1])
            d = np.minimum(d, np.hypot(dx, dy))
        return d

    def points_free(self, xy):
        return self.clearance(xy) > self.inflate

    def segment_free(self, a, b):
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        n = max(2, int(np.linalg.norm(b - a) / 0.01) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        return bool(self.points_free(a + s * (b - a)).all())

    def footprint_inside(self, pose: Pose2D, car: CarParams = F1TENTH) -> bool:
        """Exact test: all four footprint corners inside the (convex) box, none in an
        obstacle (obstacle tests use a dense sampling of the footprint outline)."""
        xs = np.linspace(-car.rear_overhang, car.length - car.rear_overhang, 12)
        ys = np.linspace(-car.half_width, car.half_width, 6)
        outline = np.array(
            [(x, y) for x in xs for y in (ys[0], ys[-1])]
            + [(x, y) for x in (xs[0], xs[-1]) for y in ys]
        )
        w = pose.transform_points(outline)
        inside = (
            (w[:, 0] > self.xmin)
            & (w[:, 0] < self.xmax)
            & (w[:, 1] > self.ymin)
            & (w[:, 1] < self.ymax)
        )
        if not inside.all():
            return False
        for x0, y0, x1, y1 in self.obstacles:
            hit = (w[:, 0] > x0) & (w[:, 0] < x1) & (w[:, 1] > y0) & (w[:, 1] < y1)
            if hit.any():
                return False
        return True


@dataclass
class KinematicCar:
    """x' = v cos th, y' = v sin th, th' = v / L tan(delta), with the car's steering-rate
    and acceleration limits applied to the commands (1 ms substeps)."""

    pose: Pose2D
    car: CarParams = F1TENTH
    speed: float = 0.0
    steer: float = 0.0

    def step(self, cmd: DriveCommand, dt: float, substep: float = 0.001) -> None:
        c = self.car
        n = max(1, round(dt / substep))
        h = dt / n
        x, y, th = self.pose.x, self.pose.y, self.pose.theta
        target_v = float(np.clip(cmd.speed, c.min_speed, c.max_speed))
        target_d = float(np.clip(cmd.steering_angle, -c.max_steer, c.max_steer))
        for _ in range(n):
            self.speed += float(np.clip(target_v - self.speed, -c.max_accel * h, c.max_accel * h))
            self.steer += float(
                np.clip(target_d - self.steer, -c.max_steer_rate * h, c.max_steer_rate * h)
            )
            x += self.speed * math.cos(th) * h
            y += self.speed * math.sin(th) * h
            th += self.speed / c.wheelbase * math.tan(self.steer) * h
        self.pose = Pose2D(x, y, th)

    def odom(self, t: float) -> Odometry:
        omega = self.speed / self.car.wheelbase * math.tan(self.steer)
        return Odometry(stamp=t, pose=self.pose, twist=Twist2D(self.speed, 0.0, omega))


def plan(points, stamp: float = 0.0) -> PlanResult:
    P = np.asarray(points, dtype=np.float64)
    return PlanResult(stamp=stamp, status="solved", path=Path(stamp, P), goal=P[-1].copy())


def failed_plan(goal, stamp: float = 0.0) -> PlanResult:
    return PlanResult(stamp=stamp, status="no_path", path=None, goal=np.asarray(goal, float))


class ClearanceOnly:
    """A CollisionMap seen only through the FreeSpace protocol: no clearance_at or
    clearance_min, so the mapper queries every point (its generic path)."""

    def __init__(self, free) -> None:
        self._free = free

    def clearance(self, xy):
        return self._free.clearance(xy)

    def points_free(self, xy):
        return self._free.points_free(xy)

    def segment_free(self, a, b):
        return self._free.segment_free(a, b)
