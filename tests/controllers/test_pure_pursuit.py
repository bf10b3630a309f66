import numpy as np
import pytest
from controller_worlds import BoxWorld, KinematicCar, failed_plan, plan

from sbamp_twin.controllers.base import Controller
from sbamp_twin.controllers.config import PurePursuitConfig
from sbamp_twin.controllers.pure_pursuit import PurePursuitController
from sbamp_twin.messages import Odometry, Pose2D
from sbamp_twin.params import F1TENTH

DT = 1.0 / 60.0


def test_satisfies_the_controller_protocol():
    c = PurePursuitController()
    assert isinstance(c, Controller) and c.arm == "rrt_pure_pursuit"


def test_without_a_path_it_stops_and_reports_no_reference():
    cmd, st = PurePursuitController().compute(Odometry(0, Pose2D(0, 0, 0)), None, 0.0)
    assert cmd.speed == 0.0 and not st.valid_reference


def test_a_failed_plan_drops_the_reference_and_the_car_brakes_to_zero():
    c = PurePursuitController()
    c.on_plan(plan([[0, 0], [5, 0]]), None)
    for k in range(30):
        cmd, st = c.compute(Odometry(k * DT, Pose2D(0, 0, 0)), None, k * DT)
    assert st.valid_reference and cmd.speed == pytest.approx(1.0)
    c.on_plan(failed_plan([5, 0]), None)
    speeds = []
    for k in range(30, 60):
        cmd, st = c.compute(Odometry(k * DT, Pose2D(0, 0, 0)), None, k * DT)
        assert not st.valid_reference
        speeds.append(cmd.speed)
    assert speeds[-1] == 0.0
    assert np.all(np.abs(np.diff(speeds)) <= F1TENTH.max_accel * DT + 1e-12)


def test_tracks_a_path_with_a_bend_then_stops_once_past_its_end():
    world = BoxWorld(-1, -1, 6, 4)
    car = KinematicCar(Pose2D(0.0, 0.0, 0.0))
    c = PurePursuitController()
    path = np.array([[0, 0], [2, 0], [3, 1], [3, 3]], dtype=float)
    c.on_plan(plan(path), world)
    valid, prev = [], 0.0
    for k in range(int(12 / DT)):
        cmd, st = c.compute(car.odom(k * DT), world, k * DT)
        assert abs(cmd.steering_angle) <= F1TENTH.max_steer + 1e-12
        assert abs(cmd.steering_angle - prev) <= F1TENTH.max_steer_rate * DT + 1e-12
        prev = cmd.steering_angle
        valid.append(st.valid_reference)
        car.step(cmd, DT)
        if st.valid_reference:
            # cross-track error to the polyline stays small
            a, b = path[:-1], path[1:]
            d = b - a
            u = np.clip(np.einsum("ij,ij->i", car.pose.xy - a, d) / (d * d).sum(1), 0, 1)
            assert np.min(np.linalg.norm(a + u[:, None] * d - car.pose.xy, axis=1)) < 0.35
    assert valid[0] and not valid[-1]
    assert np.linalg.norm(car.pose.xy - path[-1]) < 0.3 and abs(car.speed) < 1e-9


def test_steers_towards_a_lookahead_point_on_the_left():
    c = PurePursuitController(PurePursuitConfig(lookahead_m=1.0))
    c.on_plan(plan([[0, 0], [1.0, 0.5], [3, 2]]), None)
    for k in range(20):
        cmd, st = c.compute(Odometry(k * DT, Pose2D(0, 0, 0)), None, k * DT)
    # pure pursuit: delta = atan(2 L y_l / ld^2) towards the lookahead point
    y_l = st.attractor[1]
    expected = np.arctan(2 * F1TENTH.wheelbase * y_l / (st.attractor @ st.attractor))
    assert cmd.steering_angle > 0
    assert cmd.steering_angle == pytest.approx(min(expected, F1TENTH.max_steer))


def test_bad_config_is_rejected_with_a_message():
    with pytest.raises(ValueError, match="lookahead_m"):
        PurePursuitConfig(lookahead_m=0.0)
