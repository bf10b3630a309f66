"""AEB counts only what lies in the car's swept path (``SafetyConfig.aeb_path_margin_m``)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sbamp_twin.controllers.safety import SafetyConfig, SafetyLayer
from sbamp_twin.messages import DriveCommand, Odometry, Pose2D, Scan, Twist2D
from sbamp_twin.params import F1TENTH
from tests.controllers.test_safety import ANGLE_INC, ANGLE_MIN, N_BEAMS, RANGE_MAX, walls_scan

PLAIN = SafetyConfig()  # the default: every approaching beam counts
SWEPT = SafetyConfig(aeb_path_margin_m=0.25)


def post_scan(stamp: float, x: float, y: float, radius: float = 0.03) -> Scan:
    """A thin post at (x, y) in base_link: the beams that hit its disk."""
    a = ANGLE_MIN + ANGLE_INC * np.arange(N_BEAMS)
    dx, dy = x - F1TENTH.lidar_x, y
    r = np.full(N_BEAMS, np.inf)
    along = dx * np.cos(a) + dy * np.sin(a)
    miss2 = dx * dx + dy * dy - along**2
    hit = (along > 0) & (miss2 <= radius**2)
    r[hit] = along[hit] - np.sqrt(radius**2 - miss2[hit])
    return Scan(stamp, ANGLE_MIN, ANGLE_INC, 0.05, RANGE_MAX, r.astype(np.float32))


def stops(config: SafetyConfig, scan_at: object, speed: float, steer: float = 0.0,
          yaw_rate: float = 0.0, steps: int = 3, vy: float = 0.0) -> bool:
    """Whether AEB stops a car driving at ``speed`` with ``steer`` past the scan."""
    layer = SafetyLayer(config, F1TENTH)
    for k in range(steps):
        t = k / 60
        layer.on_scan(scan_at(t))  # type: ignore[operator]
        layer.on_odometry(Odometry(t, Pose2D(0.0, 0.0, 0.0), Twist2D(speed, vy, yaw_rate)))
        out = layer.filter(DriveCommand(t, speed, steer), t)
    return out.speed == 0.0 and layer.last_intervention == "aeb"


def test_side_walls_beside_a_fast_car_are_not_in_its_path() -> None:
    # 6 m/s between walls 1.4 m either side: the 45 deg beams have iTTC ~0.42 s, under the
    # 0.48 s threshold at that speed, so the plain iTTC brakes on a straight, open track.
    def side(t: float) -> Scan:
        return walls_scan(t, half_width=1.4)

    assert stops(PLAIN, side, 6.0)
    assert not stops(SWEPT, side, 6.0)


def test_a_wall_ahead_stops_the_car_exactly_as_the_plain_ittc_does() -> None:
    for v, gap in ((6.0, 2.0), (3.0, 0.8), (1.0, 0.3)):
        def ahead(t: float, gap: float = gap) -> Scan:
            return walls_scan(t, wall_ahead=F1TENTH.lr + 0.5 * F1TENTH.length + gap,
                              half_width=1.4)

        layers = []
        for cfg in (PLAIN, SWEPT):
            layer = SafetyLayer(cfg, F1TENTH)
            layer.on_scan(ahead(0.0))
            layer.on_odometry(Odometry(0.0, Pose2D(0.0, 0.0, 0.0), Twist2D(v)))
            layer.filter(DriveCommand(0.0, v, 0.0), 0.0)
            layers.append(layer)
        assert layers[0].last_min_ttc == layers[1].last_min_ttc == min(
            layers[0].last_min_ttc, gap / v + 1e-6)
        assert stops(SWEPT, ahead, v) == stops(PLAIN, ahead, v) == (gap / v < 0.4)


def test_an_obstacle_on_the_arc_the_car_turns_into_counts_and_off_it_does_not() -> None:
    # Steering 0.3 rad left at 3 m/s: turning radius L / tan(0.3) = 1.07 m. A post on that
    # arc 60 deg round the turn lies 0.53 m left, outside the straight corridor.
    radius = F1TENTH.wheelbase / math.tan(0.3)
    x, y = radius * math.sin(math.pi / 3), radius * (1.0 - math.cos(math.pi / 3))

    def post(t: float) -> Scan:
        return post_scan(t, x, y)

    assert stops(PLAIN, post, 3.0, steer=0.3)
    assert stops(SWEPT, post, 3.0, steer=0.3)
    assert not stops(SWEPT, post, 3.0, steer=-0.3)  # turning away from it
    # Commanded straight but measured turning left (the wheels lag the command): it counts.
    assert stops(SWEPT, post, 3.0, steer=0.0, yaw_rate=3.0 / radius, steps=1)


def test_every_curvature_between_straight_and_the_steering_counts() -> None:
    # Steering 0.3 rad left; a post on the arc of half that curvature, 45 deg round it:
    # 0.62 m left of straight ahead and 0.5 m outside the steering's arc, so only the fan
    # of arcs between the two holds it (a car that understeers drives there).
    kappa = 0.5 * math.tan(0.3) / F1TENTH.wheelbase
    x, y = math.sin(math.pi / 4) / kappa, (1.0 - math.cos(math.pi / 4)) / kappa

    def post(t: float) -> Scan:
        return post_scan(t, x, y)

    assert stops(PLAIN, post, 4.0, steer=0.3)
    assert stops(SWEPT, post, 4.0, steer=0.3)
    assert not stops(SWEPT, post, 4.0, steer=-0.3)


def test_a_sliding_car_sweeps_along_its_velocity_not_its_heading() -> None:
    # 6 m/s with 0.3 rad of sideslip to the left, no yaw: a post 2 m along the velocity
    # lies 0.59 m left of the heading.
    x, y = 2.0 * math.cos(0.3), 2.0 * math.sin(0.3)

    def post(t: float) -> Scan:
        return post_scan(t, x, y)

    assert stops(PLAIN, post, 6.0)
    assert not stops(SWEPT, post, 6.0)  # without the slip it is off the path
    assert stops(SWEPT, post, 6.0, vy=6.0 * math.tan(0.3))


@settings(max_examples=80, deadline=None)
@given(speed=st.floats(0.1, 1.25), steer=st.floats(-0.42, 0.42),
       posts=st.lists(st.tuples(st.floats(-0.5, 2.0), st.floats(-1.5, 1.5)), min_size=1,
                      max_size=6),
       side=st.one_of(st.none(), st.floats(0.2, 2.0)))
def test_up_to_1_25_mps_the_swept_path_changes_no_decision(
    speed: float, steer: float, posts: list[tuple[float, float]], side: float | None
) -> None:
    """What keeps the paper's 1 m/s experiments bit-identical: at those speeds everything
    the plain iTTC can flag lies inside the straight corridor."""
    body_x = (F1TENTH.lr - 0.5 * F1TENTH.length, F1TENTH.lr + 0.5 * F1TENTH.length)
    posts = [(x, y) for x, y in posts
             if not (body_x[0] - 0.05 <= x <= body_x[1] + 0.05
                     and abs(y) <= F1TENTH.half_width + 0.05)]  # not inside the car

    def scene(t: float) -> Scan:
        scan = walls_scan(t, half_width=side)
        r = scan.ranges.copy()
        for x, y in posts:
            r = np.minimum(r, post_scan(t, x, y).ranges)
        return Scan(t, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max,
                    r)

    assert stops(SWEPT, scene, speed, steer) == stops(PLAIN, scene, speed, steer)
