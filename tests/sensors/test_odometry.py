"""Behaviour of the simulated odometry."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.messages import DriveCommand, Pose2D
from sbamp_twin.sensors.odometry import OdometryConfig, OdometrySensor
from sbamp_twin.sim.world import World

STRAIGHT = Path(__file__).resolve().parents[1] / "fixtures" / "straight_40m.xml"


@pytest.fixture(scope="module")
def moving_world() -> World:
    world = World(STRAIGHT, start=Pose2D(0.0, 0.0, 0.2))
    world.apply(DriveCommand(0.0, 1.0, 0.1))
    world.step(1000)
    return world


def test_noise_free_odometry_is_the_truth(moving_world: World):
    odom = OdometrySensor(moving_world).measure(1.0)
    assert odom.pose == moving_world.pose()
    assert odom.twist == moving_world.twist()
    assert (odom.stamp, odom.frame_id, odom.child_frame_id) == (1.0, "map", "base_link")
    assert odom.twist.vx == pytest.approx(1.0, abs=0.05)
    assert OdometrySensor(moving_world).period == pytest.approx(0.01)


def test_white_noise_has_the_configured_sigma_and_is_seeded(moving_world: World):
    cfg = OdometryConfig(position_noise_std=0.05, yaw_noise_std=0.01, speed_noise_std=0.1)

    def sample(seed: int) -> np.ndarray:
        sensor = OdometrySensor(moving_world, cfg, np.random.default_rng(seed))
        out = []
        for k in range(2000):
            o = sensor.measure(0.01 * k)
            out.append((o.pose.x, o.pose.y, o.pose.theta, o.twist.vx))
        return np.array(out)

    a, b = sample(3), sample(3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, sample(4))
    truth = moving_world.pose()
    std = a.std(axis=0)
    assert std[0] == pytest.approx(0.05, rel=0.1) and std[1] == pytest.approx(0.05, rel=0.1)
    assert std[2] == pytest.approx(0.01, rel=0.1) and std[3] == pytest.approx(0.1, rel=0.1)
    assert a[:, 0].mean() == pytest.approx(truth.x, abs=0.005)


def test_drift_wanders_as_a_random_walk_in_time(moving_world: World):
    rate, seconds = 0.02, 100.0
    finals = []
    for seed in range(200):
        sensor = OdometrySensor(moving_world, OdometryConfig(drift_rate=rate),
                                np.random.default_rng(seed))
        for k in range(11):  # 10 measurements spanning 100 s
            sensor.measure(k * seconds / 10)
        finals.append(sensor.drift.x)
    # Random walk: std after T seconds is rate * sqrt(T), here 0.2 m.
    assert np.std(finals) == pytest.approx(rate * math.sqrt(seconds), rel=0.15)


def test_noisy_odometry_without_a_generator_is_refused(moving_world: World):
    with pytest.raises(ValueError, match="Generator"):
        OdometrySensor(moving_world, OdometryConfig(position_noise_std=0.1))
    with pytest.raises(ValueError, match="speed_noise_std"):
        OdometryConfig(speed_noise_std=-1.0)
