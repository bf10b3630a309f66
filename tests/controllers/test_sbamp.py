import math

import numpy as np
import pytest
from controller_worlds import BoxWorld, EmptyPlane, KinematicCar, failed_plan, plan

import sbamp_twin.controllers.sbamp as sbamp_module
from sbamp_twin.controllers.base import Controller
from sbamp_twin.controllers.config import SbampConfig
from sbamp_twin.controllers.sbamp import SbampController
from sbamp_twin.messages import Odometry, Pose2D

DT = 1.0 / 60.0


def _odom(x, y, th=0.0, t=0.0):
    return Odometry(stamp=t, pose=Pose2D(x, y, th))


def test_satisfies_the_controller_protocol():
    assert isinstance(SbampController(), Controller)
    assert SbampController().arm == "sbamp"


def test_without_a_plan_it_stops_and_has_no_reference():
    cmd, st = SbampController().compute(_odom(0, 0), None, 0.0)
    assert cmd.speed == 0.0 and not st.valid_reference


def test_fits_only_when_a_plan_arrives_never_on_the_control_path(monkeypatch):
    c = SbampController()
    c.on_plan(plan([[0, 0], [1, 0], [2, 0], [3, 0.5]]), EmptyPlane())
    assert c.stats.fits == 3

    def boom(*a, **k):
        raise AssertionError("fit called from compute")

    monkeypatch.setattr(sbamp_module, "fit", boom)
    for k in range(120):
        _, st = c.compute(_odom(0.02 * k, 0), EmptyPlane(), k * DT)
    assert st.valid_reference and c.stats.fits == 3


def test_failed_or_missing_plans_keep_converging_on_the_last_valid_waypoint():
    c = SbampController()
    c.on_plan(plan([[0, 0], [1.0, 0.0]]), None)
    _, st0 = c.compute(_odom(0, 0), None, 0.0)
    c.on_plan(failed_plan([5.0, 0.0], stamp=0.2), None)
    for k in range(1, 200):
        cmd, st = c.compute(_odom(0.0, 0.0, t=k * DT), None, k * DT)
    assert st.valid_reference
    np.testing.assert_array_equal(st.attractor, st0.attractor)
    assert cmd.speed > 0 and c.stats.plans_failed == 1


def test_attractor_is_the_next_reachable_waypoint_not_the_one_behind_a_wall():
    # wall between y = -0.3 and 0.3 at x in [1.0, 1.2]: waypoint (2, 0) is not in sight
    world = BoxWorld(-3, -2, 3, 2, obstacles=[(1.0, -0.3, 1.2, 0.3)], inflate=0.1)
    c = SbampController()
    c.on_plan(plan([[0, 0], [0.5, 1.2], [2.0, 0.0]]), world)
    _, st = c.compute(_odom(0.5, 1.15), world, 0.0)  # reached (0.5, 1.2) already
    np.testing.assert_allclose(st.attractor, [2.0, 0.0])  # in sight from here
    c.reset()
    c.on_plan(plan([[0, 0], [0.2, 0.0], [2.0, 0.0]]), world)
    _, st = c.compute(_odom(0.15, 0.0), world, 0.0)
    np.testing.assert_allclose(st.attractor, [0.2, 0.0])  # (2, 0) is behind the wall


def test_progress_is_withheld_at_the_last_reachable_waypoint_until_a_new_plan():
    world = BoxWorld(-3, -3, 3, 3, obstacles=[(0.9, -2.0, 1.1, 0.6)], inflate=0.1)
    c = SbampController()
    # waypoint 2 cuts through the wall (sparse RRT* waypoints in a tight corner)
    c.on_plan(plan([[0, 0], [0.5, 0.0], [1.6, 0.0]]), world)
    for k in range(30):
        _, st = c.compute(_odom(0.45, 0.0, t=k * DT), world, k * DT)
    np.testing.assert_allclose(st.attractor, [0.5, 0.0])
    assert c.stats.holds == 1
    # a newer plan confirms a way round the wall
    c.on_plan(plan([[0.45, 0], [0.5, 0.9], [1.6, 0.9]], stamp=0.5), world)
    for k in range(30, 60):
        _, st = c.compute(_odom(0.45, 0.0, t=k * DT), world, k * DT)
    np.testing.assert_allclose(st.attractor, [0.5, 0.9])


def _handoff_jumps(config):
    """Max per-step change of the desired velocity around a forced attractor handoff."""
    c = SbampController(config)
    c.on_plan(plan([[0, 0], [1.0, 1.0]]), None)
    prev, jumps = None, []
    for k in range(240):
        if k == 120:  # the new plan points the opposite way
            c.on_plan(plan([[0, 0], [-1.0, -0.5]], stamp=k * DT), None)
        _, st = c.compute(_odom(0.0, 0.0, t=k * DT), None, k * DT)
        if prev is not None and k > 60:
            jumps.append(np.linalg.norm(st.desired_velocity - prev))
        prev = st.desired_velocity
    return max(jumps), c


def test_attractor_handoff_changes_commanded_velocity_by_at_most_the_bound():
    bound = 0.05
    worst, c = _handoff_jumps(SbampConfig(max_velocity_jump=bound))
    assert c.stats.switches == 1
    assert worst <= bound + 1e-12


def test_dwell_time_blend_alone_spreads_the_handoff_over_many_steps():
    free_jump, _ = _handoff_jumps(SbampConfig(max_velocity_jump=1e9, dwell_time_s=0.3))
    c = SbampController()
    c.on_plan(plan([[0, 0], [1.0, 1.0]]), None)
    v_old = c._pending.models[0].velocity(np.zeros(2))
    c.on_plan(plan([[0, 0], [-1.0, -0.5]]), None)
    v_new = c._pending.models[0].velocity(np.zeros(2))
    raw = np.linalg.norm(v_new - v_old)
    # smoothstep over tau_D: peak slope 1.5 / tau_D
    assert free_jump <= 1.5 * raw * DT / 0.3 + 1e-9
    assert free_jump < 0.2 * raw


def test_dwell_time_must_be_well_above_the_control_period():
    with pytest.raises(ValueError, match="dwell_time_s"):
        SbampConfig(dwell_time_s=0.01)


def test_field_is_sampled_on_the_configured_grid_every_n_steps():
    c = SbampController(SbampConfig(field_grid_n=5, field_every_n_steps=3))
    c.on_plan(plan([[0, 0], [2.0, 0.0]]), None)
    sizes = [
        c.compute(_odom(0, 0, t=k * DT), None, k * DT)[1].field_points.shape[0] for k in range(6)
    ]
    assert sizes == [25, 0, 0, 25, 0, 0]
    _, st = c.compute(_odom(0, 0, t=1.0), None, 1.0)
    assert math.isclose(st.lyapunov, 4.0)
    np.testing.assert_allclose(st.segment, [[0, 0], [2, 0]])


def _drive(c, world, car, goal, t_end, replan_every=None, planner=None):
    reversed_ = False
    for k in range(int(t_end / DT)):
        t = k * DT
        if replan_every and k > 0 and k % replan_every == 0:
            c.on_plan(planner(car.pose.xy, t), world)
        cmd, st = c.compute(car.odom(t), world, t)
        reversed_ |= st.reversing
        car.step(cmd, DT)
        assert world.footprint_inside(car.pose), f"collision at t={t:.2f}, pose {car.pose}"
        if np.linalg.norm(car.pose.xy - goal) < 0.1 and abs(car.speed) < 0.05:
            break
    return reversed_


@pytest.mark.slow
@pytest.mark.parametrize("theta", [math.pi / 2, -math.pi / 2])
@pytest.mark.parametrize("replan", [False, True])
def test_after_90_deg_rotation_in_closed_5x2_corridor_turns_back_without_collision(theta, replan):
    world = BoxWorld(-2.5, -1.0, 2.5, 1.0, inflate=0.2)  # corridor_5x2, closed at both ends
    car = KinematicCar(Pose2D(0.0, 0.0, theta))  # facing a side wall 1 m away
    goal = np.array([1.5, 0.0])
    c = SbampController()
    c.on_plan(plan([[0, 0], [0.75, 0], goal]), world)
    reversed_ = _drive(
        c,
        world,
        car,
        goal,
        15.0,
        replan_every=18 if replan else None,
        planner=lambda xy, t: plan([xy, goal], stamp=t),
    )
    assert reversed_, "the turning circle does not fit: a multi-point turn is expected"
    assert np.linalg.norm(car.pose.xy - goal) < 0.1


@pytest.mark.slow
def test_follows_a_replanned_path_along_an_open_corridor_at_nominal_speed():
    world = BoxWorld(-1.0, -1.0, 12.0, 1.0, inflate=0.2)
    car = KinematicCar(Pose2D(0.0, 0.5, 0.0))
    goal = np.array([10.0, 0.0])

    def planner(xy, t):  # a 1 m-step "RRT*" straight to the goal
        n = max(2, int(np.linalg.norm(goal - xy)) + 1)
        return plan(np.linspace(xy, goal, n), stamp=t)

    c = SbampController()
    c.on_plan(planner(car.pose.xy, 0.0), world)
    speeds = []
    for k in range(int(14 / DT)):
        t = k * DT
        if k > 0 and k % 18 == 0:
            c.on_plan(planner(car.pose.xy, t), world)
        cmd, st = c.compute(car.odom(t), world, t)
        assert st.valid_reference
        car.step(cmd, DT)
        assert world.footprint_inside(car.pose)
        if 2.0 < car.pose.x < 7.0:
            speeds.append(cmd.speed)
    assert np.linalg.norm(car.pose.xy - goal) < 0.15
    assert np.mean(speeds) > 0.8


def test_a_car_inside_the_margin_commits_to_waypoints_along_lines_that_take_it_away():
    """A car beside an obstacle (closer than half width + margin) used to fail every sight
    line at its own position and keep an old attractor for ever; a line that never comes
    closer than the car already is (up to the margin) is reachable, others still are not."""
    world = BoxWorld(-5, -3, 5, 3, obstacles=[(-0.4, -0.3, 0.3, -0.1), (1.0, 0.6, 1.2, 2.0)],
                     inflate=0.2)
    c = SbampController()
    c.on_plan(plan([[0.0, 0.5], [-2.0, 0.5]]), world)
    _, st = c.compute(_odom(0.0, 0.5), world, 0.0)
    np.testing.assert_allclose(st.attractor, [-2.0, 0.5])
    need = c.car.half_width + c.config.los_margin_m
    assert world.clearance(np.array([[0.0, 0.0]]))[0] < need  # the car below is inside it
    c.on_plan(plan([[0.0, 0.0], [2.0, 0.3]], stamp=1.0), world)  # away from the obstacle
    _, st = c.compute(_odom(0.0, 0.0, t=1.0), world, 1.0)
    np.testing.assert_allclose(st.attractor, [2.0, 0.3])
    for k, target in enumerate(([2.0, 1.2], [2.0, -0.5])):  # through a wall; closer
        c.on_plan(plan([[0.0, 0.0], target], stamp=2.0 + k), world)
        _, st = c.compute(_odom(0.0, 0.0, t=2.0 + k), world, 2.0 + k)
        np.testing.assert_allclose(st.attractor, [2.0, 0.3])


def test_sight_lines_on_a_collision_map_decide_as_the_generic_clearance_path():
    """``_reachable`` asks a CollisionMap for per-run minima; any other FreeSpace for every
    point: the same answer on every line (clear, through walls, starting inside the margin)."""
    from controller_worlds import ClearanceOnly

    from sbamp_twin.planning.collision_map import CollisionMap

    rng = np.random.default_rng(10)
    occ = np.zeros((120, 200), dtype=bool)
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    for _ in range(12):
        r, col = int(rng.integers(0, 115)), int(rng.integers(0, 195))
        occ[r: r + int(rng.integers(1, 6)), col: col + int(rng.integers(1, 6))] = True
    world = CollisionMap(occ, occ, 0.05, Pose2D(-5.0, -3.0, 0.0))
    c = SbampController()
    seen = set()
    for _ in range(600):
        x = rng.uniform([-5, -3], [5, 3])
        target = x + rng.normal(size=2) * rng.choice([0.1, 1.0, 4.0])
        got = c._reachable(x, target, world)
        assert got == c._reachable(x, target, ClearanceOnly(world))
        seen.add(got)
    assert seen == {True, False}
