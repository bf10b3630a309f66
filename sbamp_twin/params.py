"""The car as every layer of the stack sees it: geometry and limits as plain numbers.

In a scenario ``CarParams`` is derived from the scenario's car profile
(``world.profile``, ``sim/car_profile.CarProfile.car_params``): the profile is the one
place a car's numbers are written, and the physics (which builds the MJCF car from the
same profile) and the stack cannot disagree. The defaults here are f1tenth_gym's vehicle
(Ackermann car, 1/10 scale) on the project's chassis: what a stack built without a
scenario uses, and what a profile leaves unstated takes (``CarProfile.chassis``).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from sbamp_twin.config_model import ConfigModel


class CarParams(ConfigModel):
    """Geometry and limits of the car. ``base_link`` is the centre of the rear axle.

    The one place every layer reads the car from: the grid's inflation and the waypoint
    selector (half width), the controllers' limiters, the planner's speed profile, the
    safety layer, the world (which checks the MJCF car against these numbers). A scenario
    derives it from its car profile (``world.profile``); its ``car:`` section is never
    stated differently (``Scenario`` refuses a value that disagrees with the profile).
    """

    mass: float = Field(3.74, gt=0.0, le=1000.0)
    """kg (f1tenth_gym m)."""
    yaw_inertia: float = Field(0.04712, gt=0.0, le=1000.0)
    """kg m^2 (f1tenth_gym I_z)."""
    wheelbase: float = Field(0.3302, gt=0.0, le=10.0)
    """m, rear axle to front axle (f1tenth_gym l_f + l_r = 0.15875 + 0.17145)."""
    lr: float = Field(0.17145, gt=0.0, le=10.0)
    """m, CG to rear axle (f1tenth_gym l_r; a profile: ``front_axle_load * wheelbase``)."""
    length: float = Field(0.58, gt=0.0, le=20.0)
    """m, chassis footprint (f1tenth_gym length)."""
    width: float = Field(0.31, gt=0.0, le=10.0)
    """m, chassis footprint (f1tenth_gym width)."""
    footprint_x: float = Field(0.17145, ge=-10.0, le=10.0)
    """m, centre of the footprint ahead of base_link (f1tenth_gym centres its footprint on
    its CG; the chassis box stays there whatever CG a profile gives the car)."""
    wheel_radius: float = Field(0.05, gt=0.0, le=2.0)
    """m."""
    track_width: float = Field(0.26, gt=0.0, le=10.0)
    """m, wheel centre to wheel centre (F1/10 Traxxas chassis)."""
    max_steer: float = Field(0.4189, gt=0.0, lt=math.pi / 2)
    """rad (f1tenth_gym s_max)."""
    max_steer_rate: float = Field(3.2, gt=0.0, le=100.0)
    """rad/s (f1tenth_gym sv_max)."""
    max_accel: float = Field(9.51, gt=0.0, le=100.0)
    """m/s^2 (f1tenth_gym a_max)."""
    max_decel: float = Field(9.51, gt=0.0, le=100.0)
    """m/s^2, braking (f1tenth_gym brakes at a_max too). The g-g limits every layer plans
    and brakes with (this, ``max_accel`` and ``max_lateral_accel``) come from the
    scenario's car profile like every other number here."""
    max_lateral_accel: float = Field(10.29, gt=0.0, le=100.0)
    """m/s^2, peak cornering (f1tenth_gym mu g = 1.0489 g)."""
    max_speed: float = Field(20.0, ge=0.0, le=100.0)
    """m/s (f1tenth_gym v_max)."""
    min_speed: float = Field(-5.0, ge=-100.0, le=0.0)
    """m/s, negative: reverse (f1tenth_gym v_min)."""
    lidar_x: float = Field(0.275, ge=-10.0, le=10.0)
    """m ahead of base_link (f1tenth_gym_ros racecar URDF)."""
    lidar_z: float = Field(0.12, ge=0.0, le=10.0)
    """m above the ground."""

    @model_validator(mode="after")
    def _axles_inside_chassis(self) -> CarParams:
        if self.wheelbase > self.length:
            raise ValueError("car: the wheelbase must fit in the chassis length")
        if not 0.0 < self.lr < self.wheelbase:
            raise ValueError("car: the CG (lr ahead of the rear axle) must lie between the axles")
        return self

    @property
    def lf(self) -> float:
        """m, CG to front axle."""
        return self.wheelbase - self.lr

    @property
    def half_width(self) -> float:
        return 0.5 * self.width

    @property
    def rear_overhang(self) -> float:
        """Distance from base_link (rear axle) back to the rear bumper."""
        return 0.5 * self.length - self.footprint_x

    @property
    def front_bumper_x(self) -> float:
        """m, the front bumper ahead of base_link."""
        return self.footprint_x + 0.5 * self.length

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
