"""A real-size imported map (~3,900 boxes, a 40 m ring hallway: Spielberg has 3,836): the
default world culls the walls and scans them with the hybrid lidar, and collisions, scans
and clearance agree with the exact path (every wall in the physics, one mj_multiRay)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.messages import DriveCommand, Pose2D
from sbamp_twin.sensors.lidar import Lidar, LidarConfig
from sbamp_twin.sim.map_import import import_map
from sbamp_twin.sim.world import World, WorldConfig
from tests.sensors.ring_map import HALF_WIDTH, ring_map

R_BIG = 40.0
START = Pose2D(R_BIG, 0.0, 0.5 * math.pi)
FULL = WorldConfig(cull_walls_above=10**9)  # every wall in the physics: the exact reference


@pytest.fixture(scope="module")
def big_xml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("big_ring")
    report = import_map(ring_map(d, r_mid=R_BIG), d / "ring.xml")
    assert report.rectangles >= 3500
    return d / "ring.xml"


@pytest.fixture(scope="module")
def worlds(big_xml: Path) -> tuple[World, World]:
    culled, full = World(big_xml, start=START), World(big_xml, FULL, start=START)
    assert culled.culls_walls and not full.culls_walls
    return culled, full


def test_collision_episodes_with_culling_match_every_wall_in_the_physics(
    worlds: tuple[World, World]
) -> None:
    culled, full = worlds
    for w in (culled, full):  # straight along the tangent: into the outer wall ~9 m on
        w.reset(START)
        w.apply(DriveCommand(0.0, 3.0, 0.0))
    first = []
    for w in (culled, full):
        for k in range(6000):
            w.step(5)
            if w.collision_count:
                first.append(k)
                break
    assert len(first) == 2 and first[0] == first[1] > 100
    assert culled.pose() == full.pose()
    for w in (culled, full):  # pressed on, then away: the episode count stays in step
        w.step(400)
        w.apply(DriveCommand(0.0, -1.0, 0.0))
        w.step(1500)
    assert culled.collision_count == full.collision_count >= 1
    # in contact the slots' geom ids order the contacts differently: equal to rounding
    a, b = culled.pose(), full.pose()
    assert max(abs(a.x - b.x), abs(a.y - b.y), abs(a.theta - b.theta)) < 1e-6
    assert culled.wall_slots is not None and culled.wall_slots.overflows == 0


def test_auto_lidar_and_clearance_match_the_exact_cast_on_every_wall(
    worlds: tuple[World, World]
) -> None:
    culled, full = worlds
    auto = Lidar(culled, LidarConfig(noise_std=0.0))
    exact = Lidar(full, LidarConfig(noise_std=0.0, mode="exact"))
    assert auto.mode == "hybrid"
    for w in (culled, full):
        w.reset(START)
        w.spawn_obstacle("crate", "cylinder", Pose2D(R_BIG - 0.3, 2.5, 0.0), (0.2, 0.2))
    try:
        for angle, yaw in [(0.0, 0.5 * math.pi), (0.8, 2.0), (2.5, -0.4), (4.0, math.pi)]:
            pose = Pose2D(R_BIG * math.cos(angle), R_BIG * math.sin(angle), angle + yaw)
            for w in (culled, full):
                w.reset(pose)
                w.step(20)
            a, b = auto.cast(), exact.cast()
            assert np.array_equal(a >= 0.0, b >= 0.0)
            assert np.max(np.abs(a - b)) < 1e-4
            assert culled.clearance() == pytest.approx(full.clearance(), abs=1e-9)
        assert np.max(auto.cast()) > 2.0 * HALF_WIDTH + 1.0  # far walls seen, not only near
    finally:
        for w in (culled, full):
            w.remove_obstacle("crate")
