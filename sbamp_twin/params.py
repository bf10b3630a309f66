"""The F1/10 (RoboRacer) parameter set, in one place.

Numbers are f1tenth_gym's vehicle defaults (Ackermann car, 1/10 scale) unless noted;
the MJCF model ``models/roboracer.xml`` uses the same values and says so next to each.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, slots=True)
class CarParams:
    """Geometry and limits of the car. ``base_link`` is the centre of the rear axle."""

    mass: float = 3.74  # kg (f1tenth_gym m)
    yaw_inertia: float = 0.04712  # kg m^2 (f1tenth_gym I_z)
    lf: float = 0.15875  # m, CG to front axle (f1tenth_gym)
    lr: float = 0.17145  # m, CG to rear axle (f1tenth_gym)
    length: float = 0.58  # m, chassis footprint (f1tenth_gym length)
    width: float = 0.31  # m, chassis footprint (f1tenth_gym width)
    wheel_radius: float = 0.05  # m
    track_width: float = 0.26  # m, wheel centre to wheel centre (F1/10 Traxxas chassis)
    max_steer: float = 0.4189  # rad (f1tenth_gym s_max)
    max_steer_rate: float = 3.2  # rad/s (f1tenth_gym sv_max)
    max_accel: float = 9.51  # m/s^2 (f1tenth_gym a_max)
    max_speed: float = 20.0  # m/s (f1tenth_gym v_max)
    min_speed: float = -5.0  # m/s (f1tenth_gym v_min)
    lidar_x: float = 0.275  # m ahead of base_link (f1tenth_gym_ros racecar URDF)
    lidar_z: float = 0.12  # m above the ground

    @property
    def wheelbase(self) -> float:
        return self.lf + self.lr

    @property
    def half_width(self) -> float:
        return 0.5 * self.width

    @property
    def rear_overhang(self) -> float:
        """Distance from base_link (rear axle) back to the rear bumper."""
        return 0.5 * self.length - self.lr

    def footprint_outline(self, spacing: float = 0.08) -> NDArray[np.float64]:
        """(M, 2) points on the footprint's perimeter in ``base_link``, <= ``spacing`` apart.

        The clearance of these points is the footprint's clearance to walls (a wall cannot
        lie wholly inside the car).
        """
        x0, x1 = -self.rear_overhang, self.length - self.rear_overhang
        y0, y1 = -self.half_width, self.half_width
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        pts = []
        for a, b in itertools.pairwise(corners):
            n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
            pts.append(a + (np.arange(n)[:, None] / n) * (b - a))
        return np.vstack(pts)


F1TENTH = CarParams()
