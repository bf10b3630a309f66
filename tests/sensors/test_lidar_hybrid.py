"""The hybrid lidar (wall distance field + exact rays against obstacles) on imported maps."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import Pose2D
from sbamp_twin.sensors.lidar import Lidar, LidarConfig, choose_mode, wall_field
from sbamp_twin.sim.map_import import import_map
from sbamp_twin.sim.world import World
from tests.sensors.ring_map import R_MID, RES, ring_map

CORRIDOR = Path(__file__).resolve().parents[1] / "fixtures" / "corridor_5x2.xml"


@pytest.fixture(scope="module")
def ring_xml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("ring")
    report = import_map(ring_map(d), d / "ring.xml")
    assert report.rectangles > 64  # curved walls: many boxes, the case the hybrid is for
    return d / "ring.xml"


@pytest.fixture(scope="module")
def ring_world(ring_xml: Path) -> World:
    world = World(ring_xml, start=Pose2D(R_MID, 0.0, 0.5 * math.pi))
    world.step(200)  # settled on the tyres
    return world


def exact_and_hybrid(world: World, **cfg: object) -> tuple[np.ndarray, np.ndarray]:
    exact = Lidar(world, LidarConfig(noise_std=0.0, mode="exact"))
    hybrid = Lidar(world, LidarConfig(noise_std=0.0, mode="hybrid", **cfg))
    return exact.cast(), hybrid.cast()


def test_auto_mode_is_exact_on_few_walls_and_hybrid_on_an_imported_curved_map(
    ring_world: World
):
    corridor = World(CORRIDOR)
    assert Lidar(corridor, LidarConfig(noise_std=0.0)).mode == "exact"
    assert Lidar(ring_world, LidarConfig(noise_std=0.0)).mode == "hybrid"
    walls = len(ring_world.wall_geom_ids)
    few = dict(hybrid_lattice_above_walls=walls)
    assert choose_mode(ring_world, LidarConfig(hybrid_above_walls=walls, **few)) == "exact"
    assert choose_mode(ring_world, LidarConfig(hybrid_above_walls=walls - 1, **few)) == "hybrid"
    assert choose_mode(corridor, LidarConfig(mode="hybrid")) == "hybrid"  # forced
    assert choose_mode(ring_world, LidarConfig(mode="exact")) == "exact"  # forced


def test_unknown_mode_is_refused():
    with pytest.raises(ValueError, match="mode"):
        LidarConfig(mode="fast")


@pytest.mark.parametrize("yaw", [0.0, 0.3], ids=["map_yaw_0", "map_yaw_0.3"])
def test_hybrid_scan_matches_the_exact_cast_on_an_imported_ring_within_one_cell(
    tmp_path: Path, yaw: float
):
    report = import_map(ring_map(tmp_path, yaw), tmp_path / "ring.xml")
    c, s = math.cos(yaw), math.sin(yaw)
    for theta in (0.5 * math.pi, 2.0):  # along the hallway, and across it
        start = Pose2D(R_MID * c, R_MID * s, theta + yaw)
        world = World(report.out_xml, start=start)
        world.step(200)
        exact, hybrid = exact_and_hybrid(world)
        assert wall_field(world).exact  # the boxes lie on the map's lattice
        assert np.array_equal(exact >= 0.0, hybrid >= 0.0)
        assert np.max(np.abs(exact - hybrid)) < RES + 1e-3
        # On the lattice the field is the walls themselves: far better than one cell.
        assert np.max(np.abs(exact - hybrid)) < 1e-4


def test_off_lattice_field_hits_within_one_cell_and_never_beyond_the_wall(ring_world: World):
    # A 3 cm grid does not carry the map's 5 cm lattice: the conservative raster stops
    # beams up to one cell early, never late.
    exact, hybrid = exact_and_hybrid(ring_world, field_resolution=0.03)
    assert not wall_field(ring_world, 0.03).exact
    hit = exact >= 0.0
    assert np.array_equal(hit, hybrid >= 0.0)
    assert np.all(hybrid[hit] <= exact[hit] + 1e-9)
    # The hybrid's hit point lies within one cell (diagonal) of the exact walls.
    pos, dirs = Lidar(ring_world, LidarConfig(noise_std=0.0, mode="exact")).world_rays()
    pts = pos[:2] + hybrid[hit, None] * dirs[hit, :2]
    exact_field = wall_field(ring_world)
    occ = np.argwhere(exact_field.occupied)  # (row j, col i) of the walls' cells
    g = exact_field.to_grid(pts)
    gap = np.empty(len(g))
    for k, (gx, gy) in enumerate(g):  # distance (cells) from each hit point to a wall cell
        dx = np.maximum(np.abs(gx - (occ[:, 1] + 0.5)) - 0.5, 0.0)
        dy = np.maximum(np.abs(gy - (occ[:, 0] + 0.5)) - 0.5, 0.0)
        gap[k] = np.sqrt(dx * dx + dy * dy).min()
    assert np.max(gap * exact_field.resolution) <= math.sqrt(2.0) * 0.03 + 1e-6


def test_spawned_obstacle_shows_in_the_next_hybrid_scan_and_goes_when_removed(
    ring_xml: Path
):
    world = World(ring_xml, start=Pose2D(R_MID, 0.0, 0.5 * math.pi))
    world.step(100)
    lidar = Lidar(world, LidarConfig(noise_std=0.0))
    assert lidar.mode == "hybrid"
    ahead = lidar.scan(world.time).ranges[406]  # the beam straight ahead
    for shape in ("box", "cylinder"):
        world.spawn_obstacle("crate", shape, Pose2D(R_MID, 1.5, 0.4), (0.15, 0.15))
        scan = lidar.scan(world.time)
        exact = Lidar(world, LidarConfig(noise_std=0.0, mode="exact")).cast()
        assert scan.ranges[406] < ahead - 0.5
        assert np.max(np.abs(lidar.cast() - exact)) < 1e-6  # obstacles are cast exactly
        world.remove_obstacle("crate")
        assert lidar.scan(world.time).ranges[406] == pytest.approx(ahead)


def test_car_body_never_shows_in_the_hybrid_scan(ring_world: World):
    # The car's chassis is ~0.3 m long behind the sensor: no beam may stop that close.
    scan = Lidar(ring_world, LidarConfig(noise_std=0.0, mode="hybrid")).scan(ring_world.time)
    assert np.all(scan.ranges[np.isfinite(scan.ranges)] > 0.3)
    assert not np.any(np.isneginf(scan.ranges))


def test_forced_hybrid_on_a_track_with_an_unrepresentable_wall_says_what_to_do(
    tmp_path: Path
):
    xml = tmp_path / "ball.xml"
    xml.write_text(
        '<mujoco model="ball"><compiler angle="radian"/><worldbody>'
        '<geom name="floor" type="plane" size="10 10 0.1" group="1"/>'
        '<geom name="wall_ball" type="sphere" size="0.5" pos="3 0 0.12" group="0"/>'
        "</worldbody></mujoco>"
    )
    world = World(xml)
    with pytest.raises(UserInputError, match="mode = 'exact'"):
        Lidar(world, LidarConfig(noise_std=0.0, mode="hybrid"))


def _pillar_room(directory: Path, pillars: int) -> Path:
    """A 6 x 4 m room with ``pillars`` one-cell posts, as a map_server map (few boxes, all on
    the map's lattice, like Levine hall's 33)."""
    res, w, h = 0.05, 120, 80
    img = np.full((h, w), 254, dtype=np.uint8)
    img[:2, :] = img[-2:, :] = img[:, :2] = img[:, -2:] = 0
    for k in range(pillars):
        img[10 + 12 * (k % 5), 10 + 10 * (k // 5)] = 0
    (directory / "room.pgm").write_bytes(b"P5\n%d %d\n255\n" % (w, h) + img.tobytes())
    (directory / "room.yaml").write_text(
        f"image: room.pgm\nresolution: {res}\norigin: [0.0, 0.0, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return import_map(directory / "room.yaml", directory / "room.xml").out_xml


def test_auto_mode_is_hybrid_on_an_imported_map_of_a_few_dozen_boxes_and_matches_exact(
    tmp_path: Path
):
    world = World(_pillar_room(tmp_path, 25), start=Pose2D(0.35, 1.0, 0.3))
    walls = len(world.wall_geom_ids)
    assert 16 < walls <= 64  # below the plain wall-count threshold
    lidar = Lidar(world, LidarConfig(noise_std=0.0))
    assert lidar.mode == "hybrid" and wall_field(world).exact
    exact = Lidar(world, LidarConfig(noise_std=0.0, mode="exact")).cast()
    hybrid = lidar.cast()
    assert np.array_equal(exact >= 0.0, hybrid >= 0.0)
    assert np.max(np.abs(exact - hybrid)) < 1e-4
    world.spawn_obstacle("crate", "box", Pose2D(2.0, 1.5, 0.2), (0.2, 0.2))
    exact = Lidar(world, LidarConfig(noise_std=0.0, mode="exact")).cast()
    assert np.max(np.abs(exact - lidar.cast())) < 1e-4
    few = LidarConfig(noise_std=0.0, hybrid_lattice_above_walls=walls)
    assert Lidar(world, few).mode == "exact"


def test_auto_mode_stays_exact_on_a_few_dozen_walls_off_any_lattice(tmp_path: Path):
    walls = "".join(
        f'<geom name="wall_{k}" type="box" size="0.3 0.05 0.3" pos="{k * 0.7:.3f} 2 0.3" '
        f'euler="0 0 {0.1 * k:.3f}" group="0" contype="1" conaffinity="1"/>' for k in range(30))
    xml = tmp_path / "slats.xml"
    xml.write_text(
        '<mujoco model="slats"><compiler angle="radian"/><worldbody>'
        '<geom name="floor" type="plane" size="30 30 0.1" group="1"/>' + walls
        + "</worldbody></mujoco>")
    world = World(xml)
    assert len(world.wall_geom_ids) == 30
    assert Lidar(world, LidarConfig(noise_std=0.0)).mode == "exact"
    assert not wall_field(world).exact


def test_a_new_world_on_the_same_walls_reuses_the_wall_field_and_another_map_does_not(
    ring_xml: Path, ring_world: World, tmp_path: Path
):
    # A sweep worker builds a World per trial: the field (seconds on a big map) is built
    # once per map, and only from walls that are bit for bit the same.
    first, again = (World(ring_xml, start=Pose2D(R_MID, 0.0, 0.5 * math.pi)) for _ in "ab")
    field = wall_field(first)
    assert wall_field(again) is field
    a, b = (Lidar(w, LidarConfig(noise_std=0.0, mode="hybrid")) for w in (again, ring_world))
    again.step(200)  # where the fixture's world is
    assert np.array_equal(a.cast(), b.cast())  # as from the field of its own walls
    # One wall box twice as long: a different map, a field of its own.
    text = ring_xml.read_text()
    grown = re.sub(r'(name="wall_00000"[^>]*size=")([\d.]+) ',
                   lambda m: f"{m[1]}{2 * float(m[2])} ", text, count=1)
    assert grown != text
    (tmp_path / "grown.xml").write_text(grown)
    other = World(tmp_path / "grown.xml", start=Pose2D(R_MID, 0.0, 0.5 * math.pi))
    assert wall_field(other) is not field
    assert wall_field(other).occupied.sum() > field.occupied.sum()
