"""Behaviour of the simulated TIM781 lidar."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sbamp_twin.messages import Pose2D
from sbamp_twin.sensors.lidar import GEOMGROUP, Lidar, LidarConfig
from sbamp_twin.sim.world import World

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
CORRIDOR = FIXTURES / "corridor_5x2.xml"  # free space x in [0, 5], y in [-1, 1]
# The project's own corridor track (same inner faces), built by the tracks engineer.
TRACK_CORRIDOR = Path(__file__).resolve().parents[2] / "models" / "tracks" / "corridor_5x2.xml"
OPEN_FLOOR = FIXTURES / "open_floor.xml"  # open floor, one box at x in [27.5, 28.5]
EXACT = LidarConfig(noise_std=0.0)


def corridor_ranges(laser: Pose2D, angles: np.ndarray) -> np.ndarray:
    """Analytic distance from ``laser`` along each beam to the corridor's inner faces."""
    phi = laser.theta + angles
    c, s = np.cos(phi), np.sin(phi)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (5.0 - laser.x) / c, np.where(c < 0, (0.0 - laser.x) / c, np.inf))
        ty = np.where(s > 0, (1.0 - laser.y) / s, np.where(s < 0, (-1.0 - laser.y) / s, np.inf))
    return np.minimum(tx, ty)


def test_default_beam_layout_is_the_tim781():
    cfg = LidarConfig()
    assert cfg.num_beams == 812
    assert cfg.angle_min == pytest.approx(math.radians(-135.0))
    assert cfg.angles()[-1] == pytest.approx(math.radians(135.0))
    assert math.degrees(cfg.angle_increment) == pytest.approx(0.333, abs=1e-3)
    assert (cfg.rate_hz, cfg.range_min, cfg.range_max, cfg.noise_std) == (15.0, 0.05, 25.0, 0.02)


@pytest.mark.parametrize("track", [CORRIDOR, TRACK_CORRIDOR], ids=["fixture", "track"])
@pytest.mark.parametrize(
    "start", [Pose2D(1.0, 0.0, 0.0), Pose2D(2.5, 0.4, 0.7), Pose2D(3.8, -0.5, -2.6)]
)
def test_corridor_scan_matches_the_analytic_wall_distances_within_1cm(
    track: Path, start: Pose2D
):
    world = World(track, start=start)
    world.step(300)  # settle on the tyres: the real sensor frame, pitch and all
    lidar = Lidar(world, EXACT)
    scan = lidar.scan(world.time)
    expected = corridor_ranges(world.laser_pose(), scan.angles())
    assert scan.num_beams == 812 and np.all(np.isfinite(scan.ranges))
    assert np.max(np.abs(scan.ranges - expected)) < 0.01
    assert scan.stamp == world.time and scan.frame_id == "laser"


def test_spawned_obstacle_shows_in_the_next_scan_and_goes_when_removed():
    world = World(CORRIDOR, start=Pose2D(1.0, 0.0, 0.0))
    lidar = Lidar(world, EXACT)
    laser = world.laser_pose()
    before = lidar.scan(0.0)
    world.spawn_obstacle("crate", "box", Pose2D(laser.x + 1.0, 0.0, 0.0), (0.1, 0.2))
    during = lidar.scan(0.0)
    ahead = np.argmin(np.abs(during.angles()))  # the beam straight ahead
    assert during.ranges[ahead] == pytest.approx(0.9, abs=1e-3)  # the box's near face
    assert before.ranges[ahead] == pytest.approx(5.0 - laser.x, abs=1e-3)
    world.move_obstacle("crate", Pose2D(laser.x + 0.5, 0.0, 0.0))
    assert lidar.scan(0.0).ranges[ahead] == pytest.approx(0.4, abs=1e-3)
    world.remove_obstacle("crate")
    np.testing.assert_allclose(lidar.scan(0.0).ranges, before.ranges, atol=1e-6)


def test_spawned_cylinder_shows_at_its_radius():
    world = World(CORRIDOR, start=Pose2D(1.0, 0.0, 0.0))
    laser = world.laser_pose()
    world.spawn_obstacle("post", "cylinder", Pose2D(laser.x + 2.0, 0.0, 0.0), (0.25, 0.25))
    scan = Lidar(world, EXACT).scan(0.0)
    assert scan.ranges[np.argmin(np.abs(scan.angles()))] == pytest.approx(1.75, abs=1e-3)


def test_the_car_and_the_floor_never_show():
    # The lidar sits inside the chassis collision box: any beam that saw the car would
    # read ~0. On an open floor with nothing within range every beam must read +inf.
    world = World(OPEN_FLOOR, start=Pose2D(0.0, 0.0, math.pi))  # facing away from the box
    world.step(200)
    scan = Lidar(world, LidarConfig(noise_std=0.0, range_max=25.0)).scan(0.0)
    assert np.all(scan.ranges == np.inf)
    assert scan.valid_mask().sum() == 0


def test_out_of_range_beams_follow_rep_117():
    world = World(CORRIDOR, start=Pose2D(2.0, 0.0, 0.0))
    laser = world.laser_pose()
    far = Lidar(world, LidarConfig(noise_std=0.0, range_min=0.05, range_max=1.5)).scan(0.0)
    expected = corridor_ranges(laser, far.angles())
    assert np.all(far.ranges[expected > 1.5 + 1e-3] == np.inf)
    inside = expected < 1.5 - 1e-3
    np.testing.assert_allclose(far.ranges[inside], expected[inside], atol=1e-3)
    near = Lidar(world, LidarConfig(noise_std=0.0, range_min=1.2, range_max=25.0)).scan(0.0)
    assert np.all(near.ranges[expected < 1.2 - 1e-3] == -np.inf)
    assert not np.any(near.valid_mask() & (near.ranges < 1.2))


def test_same_seed_gives_identical_noisy_scans_and_noise_has_the_set_sigma():
    def scans(seed: int) -> list[np.ndarray]:
        world = World(CORRIDOR, start=Pose2D(2.0, 0.0, 0.0))
        lidar = Lidar(world, LidarConfig(), np.random.default_rng(seed))
        return [lidar.scan(k / 15.0).ranges for k in range(5)]

    a, b, c = scans(7), scans(7), scans(8)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])
    world = World(CORRIDOR, start=Pose2D(2.0, 0.0, 0.0))
    exact = Lidar(world, EXACT).scan(0.0).ranges
    errors = np.concatenate([s - exact for s in a])
    assert np.std(errors) == pytest.approx(0.02, rel=0.1)
    assert abs(np.mean(errors)) < 0.002


def test_noisy_lidar_without_a_generator_is_refused():
    with pytest.raises(ValueError, match="Generator"):
        Lidar(World(CORRIDOR), LidarConfig(noise_std=0.02))


def test_beams_stay_in_the_sensor_plane_when_the_car_tilts():
    world = World(CORRIDOR, start=Pose2D(2.0, 0.0, 0.0))
    q = world.data.qpos
    tilt = 0.05  # rad of pitch
    q[3:7] = (math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0)
    lidar = Lidar(world, EXACT)
    _, dirs = lidar.world_rays()
    normal = world.laser_frame()[1][:, 2]  # the sensor's z axis, tilted with the car
    assert normal == pytest.approx((math.sin(tilt), 0.0, math.cos(tilt)))
    np.testing.assert_allclose(dirs @ normal, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)


def test_multiray_matches_a_loop_of_single_rays():
    world = World(CORRIDOR, start=Pose2D(1.5, 0.2, 0.3))
    world.spawn_obstacle("post", "cylinder", Pose2D(3.0, 0.3, 0.0), (0.2, 0.2))
    lidar = Lidar(world, LidarConfig(noise_std=0.0, num_beams=101))
    fast = lidar.cast()
    origin, dirs = lidar.world_rays()
    geomid = np.zeros(1, dtype=np.int32)
    slow = np.array([mujoco.mj_ray(world.model, world.data, origin, v, GEOMGROUP, True, -1,
                                   geomid) for v in dirs])
    np.testing.assert_allclose(fast, slow, atol=1e-12)


def test_scan_matches_the_stored_regression_scan():
    # Regenerate (only after a deliberate change) with the same poses and np.save.
    world = World(CORRIDOR, start=Pose2D(1.2, -0.3, 0.4))
    world.spawn_obstacle("crate", "box", Pose2D(3.0, 0.4, 0.6), (0.3, 0.15))
    world.spawn_obstacle("post", "cylinder", Pose2D(2.2, -0.6, 0.0), (0.12, 0.12))
    scan = Lidar(world, EXACT).scan(0.0)
    stored = np.load(FIXTURES / "scan_corridor_regression.npy")
    np.testing.assert_allclose(scan.ranges, stored, atol=1e-4)
