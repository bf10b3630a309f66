"""Wall culling on a big imported map: the physics collides only with the walls near the car,
and collisions, lidar and clearance agree with the world that keeps every wall."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.messages import DriveCommand, Pose2D
from sbamp_twin.sensors.lidar import Lidar, LidarConfig
from sbamp_twin.sim.map_import import import_map
from sbamp_twin.sim.world import World, WorldConfig
from tests.sensors.ring_map import HALF_WIDTH, R_MID, ring_map

START = Pose2D(R_MID, 0.0, 0.5 * math.pi)
FULL = WorldConfig(cull_walls_above=10**9)  # every wall in the physics: the exact reference


@pytest.fixture(scope="module")
def ring_xml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("ring")
    report = import_map(ring_map(d), d / "ring.xml")
    assert report.rectangles > 200
    return d / "ring.xml"


def pair(xml: Path) -> tuple[World, World]:
    culled, full = World(xml, start=START), World(xml, FULL, start=START)
    assert culled.culls_walls and not full.culls_walls
    assert culled.model.ngeom < 100 < full.model.ngeom  # the walls left the physics model
    return culled, full


def first_collision(world: World, steps: int) -> int:
    for k in range(steps):
        world.step()
        if world.collision_count:
            return k
    return -1


def test_straight_into_the_outer_wall_same_step_and_pose(ring_xml: Path) -> None:
    """Driving straight along the tangent hits the outer wall ~2.6 m on: both worlds see it
    at the same step, with bit-identical states up to it."""
    culled, full = pair(ring_xml)
    for w in (culled, full):
        w.apply(DriveCommand(0.0, 3.0, 0.0))
    k = first_collision(culled, 4000)
    assert k > 0 and first_collision(full, 4000) == k
    assert culled.pose() == full.pose()
    assert culled.wall_slots is not None and culled.wall_slots.refreshes > 3  # it moved on


def test_collision_with_a_far_wall_after_the_car_moves_there(ring_xml: Path) -> None:
    culled, full = pair(ring_xml)
    for w in (culled, full):  # to the far side of the ring, facing the inner wall
        w.teleport(-2.0 * R_MID, 0.0, 0.0)
        w.apply(DriveCommand(0.0, 2.0, 0.0))
    assert culled.pose() == full.pose()
    k = first_collision(culled, 3000)
    assert k > 0 and first_collision(full, 3000) == k


def test_slots_always_hold_every_wall_within_reach(ring_xml: Path) -> None:
    world = World(ring_xml, start=START)
    slots = world.wall_slots
    assert slots is not None
    world.apply(DriveCommand(0.0, 4.0, 0.35))  # circles round the hallway, grazing walls
    xy, rb = slots._xy, slots._rbound  # the walls' planar centres and bounding radii
    for _ in range(600):
        world.step(5)
        q = world.data.qpos[:2]
        lower = np.hypot(xy[:, 0] - q[0], xy[:, 1] - q[1]) - rb
        must = set(np.flatnonzero(lower <= slots.reach).tolist())
        assert must <= set(slots.active.tolist())
    assert slots.overflows == 0


@pytest.mark.parametrize("mode", ["exact", "hybrid"])
def test_lidar_and_clearance_see_every_wall_and_obstacle(ring_xml: Path, mode: str) -> None:
    culled, full = pair(ring_xml)
    for w in (culled, full):
        w.spawn_obstacle("crate", "box", Pose2D(R_MID, 1.2, 0.3), (0.2, 0.2))
    lidars = [Lidar(w, LidarConfig(noise_std=0.0, mode=mode)) for w in (culled, full)]
    for dx, dy, dyaw in [(0.0, 0.0, 0.0), (-R_MID, R_MID, 1.0), (-2 * R_MID, 0.0, 2.0),
                         (0.3, -R_MID - 0.2, -0.7)]:
        for w in (culled, full):
            w.teleport(dx, dy, dyaw)
            w.step(3)
        a, b = (lidar.cast() for lidar in lidars)
        assert np.array_equal(a, b)
        assert culled.clearance() == full.clearance()
    # far walls are seen, not just the ones in the slots
    assert np.max(lidars[0].cast()) > 2.0 * HALF_WIDTH + 1.0


def test_static_walls_and_ids_cover_the_whole_map(ring_xml: Path) -> None:
    culled, full = pair(ring_xml)
    assert len(culled.wall_geom_ids) == len(full.wall_geom_ids)
    assert sorted(o.name for o in culled.static_walls()) == sorted(
        o.name for o in full.static_walls())


def test_bad_culling_config_names_the_field() -> None:
    with pytest.raises(ValueError, match="wall_slots"):
        WorldConfig(wall_slots=0)
