"""Controllers: the SBAMP controller and the RRT* + pure-pursuit baseline.

Neither imports MuJoCo nor ROS; they see only ``sbamp_twin.messages`` types.
"""

from sbamp_twin.controllers.ackermann import AckermannConfig, AckermannMapper, CommandLimiter
from sbamp_twin.controllers.base import Controller
from sbamp_twin.controllers.hurwitz import (
    lambda_max_sym,
    project_negative_definite,
    project_negative_definite_cvxpy,
    project_shared_lyapunov,
)
from sbamp_twin.controllers.pure_pursuit import PurePursuitConfig, PurePursuitController
from sbamp_twin.controllers.sbamp import SbampConfig, SbampController
from sbamp_twin.controllers.seds import DemoConfig, SegmentDS, fit

__all__ = [
    "AckermannConfig",
    "AckermannMapper",
    "CommandLimiter",
    "Controller",
    "DemoConfig",
    "PurePursuitConfig",
    "PurePursuitController",
    "SbampConfig",
    "SbampController",
    "SegmentDS",
    "fit",
    "lambda_max_sym",
    "project_negative_definite",
    "project_negative_definite_cvxpy",
    "project_shared_lyapunov",
]
