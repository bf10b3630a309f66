"""Tests of the safety layer: clamps, rate limits, watchdog and iTTC braking."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sbamp_twin.controllers.safety import (
    SafetyConfig,
    SafetyLayer,
    beam_exit_distance,
    min_ttc,
)
from sbamp_twin.messages import DriveCommand, Odometry, Pose2D, Scan, Twist2D
from sbamp_twin.params import F1TENTH

# A SICK TIM781-like lidar: 270 deg at 1/3 deg.
N_BEAMS = 811
ANGLE_MIN = -0.75 * math.pi
ANGLE_INC = 1.5 * math.pi / (N_BEAMS - 1)
RANGE_MAX = 25.0
FRONT_BUMPER = F1TENTH.lr + 0.5 * F1TENTH.length  # m ahead of base_link


def walls_scan(
    stamp: float, *, wall_ahead: float | None = None, half_width: float | None = None
) -> Scan:
    """A scan of a wall across the track at x = ``wall_ahead`` (base_link frame) and/or
    side walls at y = +-``half_width``, seen from a lidar at ``F1TENTH.lidar_x``."""
    a = ANGLE_MIN + ANGLE_INC * np.arange(N_BEAMS)
    c, s = np.cos(a), np.sin(a)
    r = np.full(N_BEAMS, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        if wall_ahead is not None:
            d = (wall_ahead - F1TENTH.lidar_x) / c
            r = np.where((c > 0) & (d > 0), np.minimum(r, d), r)
        if half_width is not None:
            d = half_width / np.abs(s)
            r = np.where(s != 0, np.minimum(r, d), r)
    r = np.where(r <= RANGE_MAX, r, np.inf).astype(np.float32)
    return Scan(stamp, ANGLE_MIN, ANGLE_INC, 0.05, RANGE_MAX, r)


def odom(stamp: float, vx: float, pose: Pose2D | None = None) -> Odometry:
    return Odometry(stamp, pose or Pose2D(0.0, 0.0, 0.0), Twist2D(vx, 0.0, 0.0))


def cmd(speed: float, steer: float = 0.0, stamp: float = 0.0) -> DriveCommand:
    return DriveCommand(stamp, speed, steer)


def fed_layer(t: float, vx: float, config: SafetyConfig | None = None, **walls) -> SafetyLayer:
    layer = SafetyLayer(config or SafetyConfig(), F1TENTH)
    layer.on_scan(walls_scan(t, **walls))
    layer.on_odometry(odom(t, vx))
    return layer


# -- clamps and rate limits ----------------------------------------------------------------
steps = st.lists(
    st.tuples(
        st.floats(-50.0, 50.0),  # commanded speed
        st.floats(-3.0, 3.0),  # commanded steering
        st.floats(1e-4, 0.2),  # dt to the next control step (a clock that does not
        # advance stops the car: tested below)
    ),
    min_size=1,
    max_size=60,
)


@settings(max_examples=150, deadline=None)
@given(steps)
def test_clamps_and_rate_limits_are_never_exceeded(seq: list[tuple[float, float, float]]) -> None:
    cfg = SafetyConfig(aeb_enabled=False)
    layer = SafetyLayer(cfg, F1TENTH)
    t, prev = 0.0, DriveCommand(0.0, 0.0, 0.0)
    for speed, steer, dt in seq:
        t += dt
        layer.on_scan(walls_scan(t))
        layer.on_odometry(odom(t, prev.speed))
        out = layer.filter(cmd(speed, steer, t), t)
        assert cfg.min_speed - 1e-12 <= out.speed <= cfg.max_speed + 1e-12
        assert abs(out.steering_angle) <= layer.max_steer + 1e-12
        elapsed = min(dt, cfg.rate_dt_cap_s)
        assert abs(out.speed - prev.speed) <= layer.max_accel * elapsed + 1e-9
        assert (abs(out.steering_angle - prev.steering_angle)
                <= layer.max_steer_rate * elapsed + 1e-9)
        prev = out


def test_clamp_is_counted_and_limits_speed_and_steering() -> None:
    layer = fed_layer(0.0, 4.95)
    layer.filter(cmd(4.95), 0.0)  # start near the limit
    out = layer.filter(cmd(30.0, 2.0), 0.01)
    assert out.speed == pytest.approx(5.0)
    assert out.steering_angle == pytest.approx(3.2 * 0.01)
    assert layer.interventions["clamp"] == 1
    assert layer.interventions["rate_limit"] == 1
    assert layer.last_intervention == "rate_limit"


def test_limits_are_the_tighter_of_config_and_car() -> None:
    layer = SafetyLayer(SafetyConfig(max_speed=50.0, max_steer=1.0), F1TENTH)
    assert layer.max_speed == F1TENTH.max_speed
    assert layer.max_steer == F1TENTH.max_steer


def test_non_finite_command_becomes_a_stop_with_the_previous_steering() -> None:
    layer = fed_layer(0.0, 1.0)
    layer.filter(cmd(1.0, 0.0), 0.0)
    layer.filter(cmd(1.0, 0.1), 0.05)
    out = layer.filter(cmd(math.nan, math.inf), 0.1)
    assert out.speed == 0.0
    assert out.steering_angle == pytest.approx(0.1)
    assert layer.last_intervention == "watchdog"


def test_config_rejects_a_positive_reverse_limit() -> None:
    with pytest.raises(ValueError, match="min_speed"):
        SafetyConfig(min_speed=0.5)


# -- watchdog -----------------------------------------------------------------------------
@pytest.mark.parametrize("silenced", ["scan", "odometry"])
def test_watchdog_stops_within_one_control_period_after_inputs_go_stale(silenced: str) -> None:
    """Fake clock: scans at 15 Hz, odometry at 100 Hz, control at 60 Hz; one input stops
    at t = 1 s. The first zero-speed command must come within one control period of the
    moment that input becomes older than the 100 ms threshold."""
    layer = SafetyLayer(SafetyConfig(), F1TENTH)
    control_dt, scan_dt, odom_dt = 1 / 60, 1 / 15, 1 / 100
    events = []
    events += [(k * scan_dt, "scan") for k in range(int(2.0 / scan_dt))]
    events += [(k * odom_dt, "odometry") for k in range(int(2.0 / odom_dt))]
    events += [(k * control_dt, "control") for k in range(1, int(2.0 / control_dt))]
    last_input = -math.inf
    first_stop = None
    speed = 0.0
    for t, kind in sorted(events):
        if kind == silenced and t > 1.0:
            continue
        if kind == "scan":
            layer.on_scan(walls_scan(t, half_width=1.0))
        elif kind == "odometry":
            layer.on_odometry(odom(t, speed))
        if kind == silenced:
            last_input = t
        if kind == "control":
            out = layer.filter(cmd(1.0), t)
            speed = out.speed
            if t > 0.5 and t < 1.0:
                assert out.speed > 0.5  # driving normally while inputs are fresh
            if out.speed == 0.0 and t > 0.5 and first_stop is None:
                first_stop = t
    assert first_stop is not None
    stale_at = last_input + 0.1
    assert stale_at - 1e-9 <= first_stop <= stale_at + control_dt + 1e-9
    assert layer.episodes["watchdog"] == 1


def test_watchdog_stops_when_nothing_arrived_yet() -> None:
    layer = SafetyLayer(SafetyConfig(), F1TENTH)
    assert layer.filter(cmd(1.0), 0.0).speed == 0.0
    layer.on_scan(walls_scan(0.01))
    assert layer.filter(cmd(1.0), 0.02).speed == 0.0
    assert "no odometry" in layer.last_detail


def test_watchdog_stops_on_a_nan_pose() -> None:
    layer = fed_layer(0.0, 1.0)
    layer.filter(cmd(1.0), 0.0)
    assert layer.filter(cmd(1.0), 0.016).speed > 0.0
    layer.on_odometry(odom(0.02, 1.0, Pose2D(math.nan, 0.0, 0.0)))
    assert layer.filter(cmd(1.0), 0.033).speed == 0.0
    assert layer.last_stop_reason == "odometry_non_finite_pose"


# -- AEB ------------------------------------------------------------------------------------
def test_aeb_brakes_for_a_wall_ahead_at_speed() -> None:
    # 3 m/s, bumper 0.8 m from the wall: TTC ~0.27 s < 0.4 s.
    layer = fed_layer(0.0, 3.0, wall_ahead=FRONT_BUMPER + 0.8, half_width=1.0)
    layer.filter(cmd(3.0), -0.01)
    out = layer.filter(cmd(3.0), 0.0)
    assert out.speed == 0.0
    assert layer.last_intervention == "aeb"
    assert layer.last_min_ttc == pytest.approx(0.8 / 3.0, rel=1e-3)


def test_aeb_stays_quiet_for_walls_beside_the_car_in_a_2m_corridor_at_1mps() -> None:
    layer = SafetyLayer(SafetyConfig(), F1TENTH)
    for k in range(120):
        t = k / 60
        layer.on_scan(walls_scan(t, half_width=1.0))
        layer.on_odometry(odom(t, 1.0))
        out = layer.filter(cmd(1.0, 0.2 * math.sin(t)), t)
        assert out.speed > 0.0
    assert layer.interventions["aeb"] == 0
    assert layer.last_min_ttc > 1.5


def test_aeb_stays_quiet_when_stopped_next_to_a_wall() -> None:
    layer = SafetyLayer(SafetyConfig(), F1TENTH)
    for k in range(10):
        t = k / 60
        layer.on_scan(walls_scan(t, wall_ahead=FRONT_BUMPER + 0.05, half_width=0.3))
        layer.on_odometry(odom(t, 0.0))
        assert layer.filter(cmd(0.0), t).speed == 0.0
    assert layer.interventions["aeb"] == 0
    assert layer.last_min_ttc == math.inf


def test_aeb_does_not_let_a_standing_car_drive_into_a_wall_it_touches() -> None:
    layer = fed_layer(0.0, 0.0, wall_ahead=FRONT_BUMPER + 0.01)
    outs = []
    for k in range(30):
        t = k / 60
        layer.on_scan(walls_scan(t, wall_ahead=FRONT_BUMPER + 0.01))
        layer.on_odometry(odom(t, 0.0))
        outs.append(layer.filter(cmd(1.0), t).speed)
    assert max(outs) < SafetyConfig().aeb_min_speed + 9.51 / 60


def test_aeb_ignores_walls_behind_when_driving_forward_and_uses_them_in_reverse() -> None:
    # Side-rear beams of the 270 deg lidar see a corridor; ahead is open.
    cos_a = np.cos(np.array([-2.0, 2.0]))
    to_contact = np.array([0.2, 0.2])
    assert min_ttc(cos_a, to_contact, 2.0) == math.inf
    assert min_ttc(cos_a, to_contact, -2.0) == pytest.approx(0.2 / (2.0 * -math.cos(2.0)))


def test_beam_exit_distance_reaches_the_bumper_ahead_and_the_side_abeam() -> None:
    d = beam_exit_distance(np.array([0.0, math.pi / 2]), F1TENTH.lidar_x, F1TENTH)
    assert d[0] == pytest.approx(FRONT_BUMPER - F1TENTH.lidar_x)
    assert d[1] == pytest.approx(F1TENTH.half_width)


def test_aeb_stops_a_kinematic_car_before_a_wall() -> None:
    """Closed loop: the car's speed follows the filtered command with a_max and 30 ms of
    actuation delay; a controller that ignores the wall asks for 3 m/s throughout."""
    wall = 6.0  # x of the wall in the start base_link frame
    dt, x, v = 1 / 100, 0.0, 3.0
    layer = SafetyLayer(SafetyConfig(), F1TENTH)
    delay = [3.0, 3.0, 3.0]
    for k in range(400):
        t = k * dt
        layer.on_scan(walls_scan(t, wall_ahead=wall - x, half_width=1.0))
        layer.on_odometry(odom(t, v))
        delay.append(layer.filter(cmd(3.0), t).speed)
        target = delay.pop(0)
        v += float(np.clip(target - v, -9.51 * dt, 9.51 * dt))
        x += v * dt
        assert x + FRONT_BUMPER < wall, f"hit the wall at t={t:.2f}"
    assert v < 0.2
    assert layer.episodes["aeb"] >= 1


def test_interventions_count_steps_and_episodes_separately() -> None:
    layer = fed_layer(0.0, 0.0)
    t = 0.0
    for _ in range(3):  # three clamp steps, one episode
        t += 0.01
        layer.filter(cmd(-9.0), t)
    t += 0.01
    layer.filter(cmd(-1.0), t)  # no clamp
    t += 0.01
    layer.filter(cmd(-9.0), t)  # clamp again: a second episode
    report = layer.report()
    assert report["steps"]["clamp"] == 4
    assert report["episodes"]["clamp"] == 2


def test_min_ttc_equals_the_masked_numpy_minimum_bit_for_bit():
    from sbamp_twin.controllers.safety import _TINY_CLOSING

    rng = np.random.default_rng(5)
    for _ in range(500):
        n = int(rng.integers(0, 900))
        cos_a = np.cos(rng.uniform(-2.4, 2.4, n))
        r = rng.uniform(0.0, 10.0, n)
        v = float(rng.choice([0.0, 1e-9, -1.0, 0.3, 2.0])) * float(rng.random())
        closing = v * cos_a
        app = closing > _TINY_CLOSING
        ref = math.inf if not app.any() else float(np.min(r[app] / closing[app]))
        assert min_ttc(cos_a, r, v) == ref


def test_aeb_over_both_speeds_equals_min_ttc_per_speed_and_beam_set_bit_for_bit():
    from sbamp_twin.controllers.safety import SweptPath, _Beams

    rng = np.random.default_rng(6)
    for it in range(300):
        layer = SafetyLayer(SafetyConfig(aeb_path_margin_m=None if it % 3 == 0 else 0.05))
        sets = []
        for _ in range(2):
            n = int(rng.integers(0, 400))
            a = rng.uniform(-2.4, 2.4, n)
            r = rng.uniform(0.0, 10.0, n)
            if n and it % 7 == 0:
                r[int(rng.integers(n))] = np.nan  # a NaN iTTC: passed over, as min(ttc, nan)
            sets.append(_Beams(np.cos(a), r, r * np.cos(a), r * np.sin(a)))
        layer._aeb_usable, layer._aeb_refused = sets
        layer._steer_now = float(rng.uniform(-0.4, 0.4))
        measured = float(rng.choice([0.0, 0.05, 1.0, -1.0, 3.0]))
        layer._odom = Odometry(0.0, Pose2D(0.0, 0.0, 0.0),
                               Twist2D(measured, float(rng.normal() * 0.1),
                                       float(rng.normal())))
        commanded = float(rng.choice([0.0, 0.05, 0.5, -0.5, 2.0]))
        fan = layer._path_fan()
        want = math.inf
        for beams in sets:
            if beams.cos.shape[0]:
                path = None if fan is None else SweptPath(beams.x, beams.y, *fan)
                for v in (measured, commanded):
                    if abs(v) >= layer.config.aeb_min_speed:
                        want = min(want, min_ttc(beams.cos, beams.to_contact, v, path))
        assert layer._aeb_ttc(commanded) == want
