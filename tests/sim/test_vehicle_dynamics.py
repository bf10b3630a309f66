"""The twin against an independent single-track Pacejka model with the same profile, and the
drivetrain's launch / braking (issue 12's done-when criteria)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.messages import DriveCommand, Pose2D
from sbamp_twin.sim.single_track import params_from_profile, simulate, steady_state
from sbamp_twin.sim.world import World, WorldConfig

SPEEDS = (1.0, 3.0, 5.0, 7.0)
DELTAS = (0.05, 0.1, 0.2, 0.3, 0.4)


def steady_twin(world: World, speed: float, delta: float) -> tuple[float, float]:
    """(yaw rate, lateral acceleration) after 6 s at constant commands."""
    world.reset(Pose2D(0.0, 0.0, 0.0))
    world.apply(DriveCommand(0.0, speed, delta))
    world.step(6000)
    tw = world.twist()
    return tw.omega, tw.vx * tw.omega


@pytest.fixture(scope="module")
def grid(request: pytest.FixtureRequest) -> dict[tuple[float, float], tuple]:
    floor = Path(__file__).resolve().parents[1] / "fixtures" / "open_floor.xml"
    world = World(floor)
    p = params_from_profile(world.profile)
    out = {}
    for v in SPEEDS:
        for d in DELTAS:
            ref, settled = steady_state(p, v, d)
            out[(v, d)] = (*steady_twin(world, v, d), ref[5], settled)
    out["profile"] = world.profile  # type: ignore[index]
    return out


def test_steady_state_yaw_rate_within_10_percent_of_the_single_track_model(grid):
    checked = 0
    for (v, d), (r_twin, _, r_ref, settled) in ((k, x) for k, x in grid.items()
                                                 if k != "profile"):
        if settled:
            checked += 1
            assert r_twin == pytest.approx(r_ref, rel=0.10), (v, d)
    assert checked >= 14  # the reference settles on most of the grid


def test_max_lateral_acceleration_within_10_percent_of_the_profile_peak(grid):
    peak = grid["profile"].peak_lateral_accel()
    ay = max(abs(x[1]) for k, x in grid.items() if k != "profile")
    assert ay == pytest.approx(peak, rel=0.10)


def test_understeer_gradient_has_the_reference_sign(grid):
    # K = d(delta - L r / v) / d a_y over the linear range (small steering, all speeds)
    wheelbase = 0.3302
    rows = [(v, d, x) for (v, d), x in ((k, x) for k, x in grid.items() if k != "profile")
            if d <= 0.1 and v >= 3.0]
    a_twin = np.array([x[1] for _, _, x in rows])
    k_twin = np.array([d - wheelbase * x[0] / v for v, d, x in rows])
    a_ref = np.array([v * x[2] for v, _, x in rows])
    k_ref = np.array([d - wheelbase * x[2] / v for v, d, x in rows])
    slope_twin = np.polyfit(a_twin, k_twin, 1)[0]
    slope_ref = np.polyfit(a_ref, k_ref, 1)[0]
    assert slope_ref > 0.0  # the NUC2 tyres understeer
    assert math.copysign(1.0, slope_twin) == math.copysign(1.0, slope_ref)


@pytest.mark.parametrize("profile", ["forzaeth_nuc2", "f1tenth_gym"])
def test_braking_from_5mps_stops_within_15_percent_of_the_profile_distance(
        straight_xml: Path, profile: str):
    world = World(straight_xml, WorldConfig(profile=profile), start=Pose2D(-4.0, 0.0, 0.0))
    world.apply(DriveCommand(0.0, 5.0, 0.0))
    world.step(3000)
    x0, v0 = world.pose().x, world.speed
    world.apply(DriveCommand(world.time, 0.0, 0.0))
    lowest = math.inf
    for _ in range(3000):
        world.step()
        lowest = min(lowest, float(world.vehicle.tyre_forces()["fz"].min()))
        if world.speed < 0.01:
            break
    distance = world.pose().x - x0
    expected = v0**2 / (2.0 * world.profile.drivetrain.max_decel)
    assert distance == pytest.approx(expected, rel=0.15)
    assert lowest > 1.0  # every tyre stays on the ground (N of normal load)


@pytest.mark.parametrize("profile", ["forzaeth_nuc2", "f1tenth_gym"])
def test_full_throttle_launch_keeps_every_tyre_on_the_ground(straight_xml: Path, profile: str):
    world = World(straight_xml, WorldConfig(profile=profile), start=Pose2D(-4.0, 0.0, 0.0))
    world.step(50)  # settle on the contacts
    world.apply(DriveCommand(world.time, 20.0, 0.0))
    lowest, t5 = math.inf, None
    for _ in range(3000):
        world.step()
        lowest = min(lowest, float(world.vehicle.tyre_forces()["fz"].min()))
        if t5 is None and world.speed >= 5.0:
            t5 = world.time
    assert lowest > 1.0
    # 0 -> 5 m/s no faster than the profile's acceleration limit allows, and not far slower
    assert t5 is not None and t5 >= 5.0 / world.profile.drivetrain.max_accel
    assert t5 <= 1.3 * 5.0 / world.profile.drivetrain.max_accel + 0.1


def test_step_steer_response_follows_the_single_track_model(open_floor_xml: Path):
    world = World(open_floor_xml)
    p = params_from_profile(world.profile)
    world.apply(DriveCommand(0.0, 3.0, 0.0))
    world.step(3000)
    world.apply(DriveCommand(world.time, 3.0, 0.1))
    rates = []
    for _ in range(100):
        world.step(10)
        rates.append(world.twist().omega)
    n = 1000
    delta_ref = np.empty(n)
    d = 0.0  # the world's rate limit on the set point, then the servo lag in both models
    for k in range(n):
        d = min(0.1, d + world.config.max_steer_rate * world.config.physics_dt)
        delta_ref[k] = d
    ref = simulate(p, np.full(n, 3.0), delta_ref, 0.001, np.array([0, 0, 0, 3.0, 0, 0, 0]))
    ref_rates = ref[10::10, 5]
    assert np.max(np.abs(np.array(rates) - ref_rates)) <= 0.1 * np.max(ref_rates)
