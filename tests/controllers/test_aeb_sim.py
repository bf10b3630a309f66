"""AEB in the real simulator: a car commanded straight at a wall stops before it."""

from __future__ import annotations

import numpy as np
import pytest

from sbamp_twin.controllers.safety import SafetyConfig, SafetyLayer
from sbamp_twin.messages import DriveCommand, Pose2D
from sbamp_twin.sensors.lidar import Lidar, LidarConfig
from sbamp_twin.sensors.odometry import OdometrySensor
from sbamp_twin.sim.tracks import load_track
from sbamp_twin.sim.world import World

pytestmark = pytest.mark.slow


def drive_at_the_end_wall(aeb: bool, speed: float) -> tuple[World, SafetyLayer]:
    """Command ``speed`` straight at the corridor's east wall (3.5 m ahead) for 4 s; the
    only thing between the command and the car is the safety layer."""
    world = World(load_track("corridor_5x2").xml_path)
    world.reset(Pose2D(1.0, 0.0, 0.0))
    lidar = Lidar(world, LidarConfig(noise_std=0.02), rng=np.random.default_rng(0))
    odom = OdometrySensor(world)
    safety = SafetyLayer(SafetyConfig(aeb_enabled=aeb))
    for tick in range(4000):
        t = tick * 1e-3
        if tick % 10 == 0:
            safety.on_odometry(odom.measure(t))
        if tick % 67 == 0:
            safety.on_scan(lidar.scan(t))
        if tick % 17 == 0:
            world.apply(safety.filter(DriveCommand(t, speed, 0.0), t))
        world.step()
    return world, safety


@pytest.mark.parametrize("speed", [1.0, 2.0])
def test_aeb_stops_the_car_before_the_wall(speed: float) -> None:
    world, safety = drive_at_the_end_wall(aeb=True, speed=speed)
    # It really drove at the wall (the bumper is 0.46 m ahead of base_link, the wall at
    # x = 5), braked, and never touched it: the command kept asking for full speed, so the
    # car creeps up in short AEB-limited steps but stops short every time.
    assert world.pose().x > 4.0
    assert world.collision_count == 0
    assert world.clearance() > 0.05
    assert safety.episodes["aeb"] >= 1


def test_without_aeb_the_same_command_hits_the_wall() -> None:
    world, _ = drive_at_the_end_wall(aeb=False, speed=2.0)
    assert world.collision_count >= 1
