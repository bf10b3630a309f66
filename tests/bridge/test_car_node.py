"""The twin's car node with fake topics: what it does with the drive commands it gets."""

from __future__ import annotations

import math

from sbamp_twin.bridge.node import CarNode
from sbamp_twin.messages import DriveCommand, Pose2D
from sbamp_twin.ros.config import HardwareConfig
from sbamp_twin.ros.convert import drive_to_ros
from tests.hardware.test_node import TYPES, FakeRos


def _car() -> tuple[FakeRos, CarNode]:
    ros = FakeRos()
    return ros, CarNode(ros, HardwareConfig(), TYPES, laser_offset=Pose2D(0.275, 0.0, 0.0))


def test_a_non_finite_drive_command_is_a_stop_with_the_steering_held_and_named_once() -> None:
    """A foreign node's NaN speed (a division by zero) used to crash the bridge (the
    world refuses non-finite commands) with a traceback."""
    ros, car = _car()
    events = ros.publishers["/sbamp_twin/events"][1].messages
    car.sim_time = 1.0
    ros.deliver("/drive", drive_to_ros(TYPES, DriveCommand(1.0, 1.5, 0.2)))
    for k, (speed, steer) in enumerate([(math.nan, 0.0), (1.0, math.inf), (math.nan, math.nan)]):
        car.sim_time = 1.1 + 0.05 * k
        ros.deliver("/drive", drive_to_ros(TYPES, DriveCommand(car.sim_time, speed, steer)))
        command, fresh = car.command(car.sim_time, 0.0)
        assert fresh and command.speed == 0.0 and command.steering_angle == 0.2
    assert [e.data for e in events] == [
        "/drive speed nan, steering 0.0 at t=1.100 s: not a number, zero speed (steering "
        "held) until a finite command arrives"]
    car.sim_time = 1.3
    ros.deliver("/drive", drive_to_ros(TYPES, DriveCommand(1.3, 1.0, -0.1)))
    command, _ = car.command(1.3, 0.0)
    assert (command.speed, command.steering_angle) == (1.0, -0.1)
    assert events[-1].data == "/drive is finite again at t=1.300 s"
