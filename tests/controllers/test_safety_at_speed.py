"""The safety layer at racing speed in the real simulator: AEB's threshold comes from the
car's braking and latency, and the watchdog stops a fast car within its braking distance."""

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


def drive(speed: float, config: SafetyConfig, scans_until: float = np.inf, start_x: float = 30.0,
          seconds: float = 4.0) -> tuple[World, SafetyLayer, list[tuple[float, float]]]:
    """Command ``speed`` straight at the straightaway's east wall (inner face x = 42)
    through the safety layer alone; scans stop arriving after ``scans_until``."""
    world = World(load_track("straightaway").xml_path)
    world.reset(Pose2D(start_x, 0.0, 0.0))
    lidar = Lidar(world, LidarConfig(noise_std=0.02), rng=np.random.default_rng(0))
    odom = OdometrySensor(world)
    safety = SafetyLayer(config, world.profile.car_params())
    trace = []
    for tick in range(round(seconds * 1000)):
        t = tick * 1e-3
        if tick % 10 == 0:
            safety.on_odometry(odom.measure(t))
            trace.append((t, world.pose().x, world.speed))
        if tick % 67 == 0 and t <= scans_until:
            safety.on_scan(lidar.scan(t))
        if tick % 17 == 0:
            world.apply(safety.filter(DriveCommand(t, speed, 0.0), t))
        world.step()
    return world, safety, trace


def test_aeb_threshold_grows_with_speed_from_the_cars_braking() -> None:
    safety = SafetyLayer(SafetyConfig(aeb_latency_s=0.1, aeb_margin_s=0.1))  # explicit values
    a = safety.car.max_decel
    assert safety.aeb_threshold(1.0) == 0.4  # the low-speed floor
    assert safety.aeb_threshold(6.0) == pytest.approx(0.2 + 6.0 / (2 * a))


@pytest.mark.parametrize("speed", [5.0, 7.0])
def test_aeb_stops_a_fast_car_before_the_wall(speed: float) -> None:
    world, safety, _ = drive(speed, SafetyConfig(max_speed=speed), start_x=28.0)
    assert world.pose().x > 38.0  # it drove at the wall at speed
    assert world.collision_count == 0
    assert world.clearance() > 0.05
    assert safety.episodes["aeb"] >= 1


def test_watchdog_stops_a_fast_car_within_its_braking_distance() -> None:
    v, t_last = 5.0, 2.5
    world, safety, trace = drive(v, SafetyConfig(max_speed=v, aeb_enabled=False),
                                 scans_until=t_last, start_x=0.0)
    tr = np.array(trace)
    at_last = tr[np.searchsorted(tr[:, 0], t_last)]
    assert at_last[2] > 0.95 * v  # at speed when the lidar went silent
    stopped = tr[(tr[:, 0] > t_last) & (tr[:, 2] < 0.01)]
    assert len(stopped), "the car never stopped"
    travelled = stopped[0, 1] - at_last[1]
    a = world.profile.drivetrain.max_decel
    timeout = safety.config.stale_timeout_s
    # the stale timeout plus a lidar period and a control period at speed, then braking
    bound = v * (timeout + 0.067 + 0.017) + 1.15 * v**2 / (2 * a)
    assert travelled <= bound
    assert safety.stops.get("scan_timeout", 0) >= 1 or safety.episodes["watchdog"] >= 1


def test_a_constant_threshold_is_too_late_at_7_mps() -> None:
    """The old constant 0.4 s (no latency or margin): at 7 m/s the car reaches the wall."""
    world, _, _ = drive(7.0, SafetyConfig(max_speed=7.0, aeb_latency_s=0.0, aeb_margin_s=0.0),
                        start_x=28.0)
    assert world.collision_count >= 1
