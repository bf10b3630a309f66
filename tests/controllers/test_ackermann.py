import math

import numpy as np
import pytest
from controller_worlds import BoxWorld, ClearanceOnly, EmptyPlane, KinematicCar
from hypothesis import given, settings
from hypothesis import strategies as st

from sbamp_twin.controllers.ackermann import AckermannConfig, AckermannMapper, arc_poses
from sbamp_twin.messages import Odometry, Pose2D
from sbamp_twin.params import F1TENTH
from sbamp_twin.planning.collision_map import CollisionMap, inflate
from sbamp_twin.planning.config import GridConfig

DT = 1.0 / 60.0
vel = st.tuples(st.floats(-5, 5), st.floats(-5, 5))
pose = st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-math.pi, math.pi))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(vel, pose), min_size=2, max_size=40), st.booleans(), st.floats(0.3, 3))
def test_mapping_never_exceeds_steering_rate_speed_or_accel_limits(seq, walls, nominal):
    m = AckermannMapper(AckermannConfig(nominal_speed=nominal))
    free = BoxWorld(-2.5, -1.0, 2.5, 1.0) if walls else None
    prev_speed, prev_steer = 0.0, 0.0
    for k, ((vx, vy), (x, y, th)) in enumerate(seq):
        odom = Odometry(stamp=k * DT, pose=Pose2D(x, y, th))
        cmd, _ = m.command(np.array([vx, vy]), odom, free, k * DT, DT)
        assert abs(cmd.steering_angle) <= F1TENTH.max_steer + 1e-12
        assert abs(cmd.steering_angle - prev_steer) <= F1TENTH.max_steer_rate * DT + 1e-12
        assert abs(cmd.speed) <= nominal + 1e-12
        assert abs(cmd.speed - prev_speed) <= F1TENTH.max_accel * DT + 1e-12
        prev_speed, prev_steer = cmd.speed, cmd.steering_angle


def _settle(m, v, odom, free, n=60):
    for k in range(n):
        cmd, rev = m.command(np.asarray(v, float), odom, free, k * DT, DT)
    return cmd, rev


def test_target_ahead_drives_straight_at_capped_speed():
    cmd, rev = _settle(AckermannMapper(), [3.0, 0.0], Odometry(0, Pose2D(0, 0, 0)), EmptyPlane())
    assert not rev and cmd.speed == 1.0 and abs(cmd.steering_angle) < 1e-9


def test_target_to_the_left_steers_left_and_slows_with_heading_error():
    straight, _ = _settle(AckermannMapper(), [1.0, 0.0], Odometry(0, Pose2D(0, 0, 0)), None)
    left, _ = _settle(AckermannMapper(), [0.7, 0.7], Odometry(0, Pose2D(0, 0, 0)), None)
    assert left.steering_angle > 0.1
    assert 0 < left.speed < straight.speed


def test_speed_drops_near_obstacles_ahead():
    world = BoxWorld(-2.5, -1.0, 2.5, 1.0)
    far, _ = _settle(AckermannMapper(), [1.0, 0.0], Odometry(0, Pose2D(0.0, 0, 0)), world)
    near, _ = _settle(AckermannMapper(), [1.0, 0.0], Odometry(0, Pose2D(1.85, 0, 0)), world)
    assert near.speed < 0.5 * far.speed


def test_target_behind_with_wall_ahead_reverses_with_mirrored_steering():
    # 2 m corridor, car across it facing the +y wall, target along +x (to its right)
    world = BoxWorld(-2.5, -1.0, 2.5, 1.0)
    odom = Odometry(0, Pose2D(0.0, 0.0, math.pi / 2))
    cmd, rev = _settle(AckermannMapper(), [1.0, 0.0], odom, world, n=40)
    assert rev and cmd.speed < 0
    # a right turn (yaw rate < 0) in reverse needs left steering
    assert cmd.steering_angle > 0
    assert cmd.speed / F1TENTH.wheelbase * math.tan(cmd.steering_angle) < 0


def test_a_reverse_manoeuvre_waits_for_the_steering_before_moving():
    """A lagging servo must have the new angle before the car moves, or the move turns the
    car the wrong way first: speed stays 0 until the steering swung and settled."""
    world = BoxWorld(-2.5, -1.0, 2.5, 1.0)
    odom = Odometry(0, Pose2D(0.0, 0.0, math.pi / 2))
    m = AckermannMapper()
    cfg = m.config
    first_rev, first_move = None, None
    for k in range(60):
        cmd, rev = m.command(np.asarray([1.0, 0.0]), odom, world, k * DT, DT)
        if rev and first_rev is None:
            first_rev = k * DT
        if rev and cmd.speed < 0 and first_move is None:
            first_move = k * DT
            assert abs(cmd.steering_angle) == pytest.approx(F1TENTH.max_steer)
    assert first_rev is not None and first_move is not None
    assert first_move - first_rev >= cfg.steer_settle_s - 1e-9


def test_without_free_space_it_never_reverses():
    odom = Odometry(0, Pose2D(0.0, 0.0, math.pi / 2))
    cmd, rev = _settle(AckermannMapper(), [1.0, 0.0], odom, None)
    assert not rev and cmd.speed > 0


def test_arc_poses_follow_the_bicycle_model():
    P = arc_poses(Pose2D(0, 0, 0), F1TENTH.max_steer, math.pi * 0.7, 0.01, F1TENTH)
    R = F1TENTH.wheelbase / math.tan(F1TENTH.max_steer)
    np.testing.assert_allclose(np.hypot(P[:, 0], P[:, 1] - R), R, atol=1e-9)
    np.testing.assert_allclose(P[-1, 2], math.pi * 0.7 / R)


def test_compiled_footprint_arc_equals_arc_poses_and_the_numpy_transform_exactly():
    from sbamp_twin.controllers.ackermann import _footprint_along_arc

    m = AckermannMapper(AckermannConfig(), F1TENTH)
    cx, cy = m._circles[:, 0], m._circles[:, 1]
    rng = np.random.default_rng(3)
    for _ in range(2000):
        pose = Pose2D(*(rng.normal(size=2) * 10.0), float(rng.uniform(-7.0, 7.0)))
        steer = float(rng.choice([0.0, 1e-12, rng.uniform(-0.42, 0.42), F1TENTH.max_steer]))
        dist = float(rng.choice([0.12, -0.12, 0.8, -0.8, rng.uniform(-1.0, 1.0)]))
        P = arc_poses(pose, steer, dist, 0.06, F1TENTH)
        c, s = np.cos(P[:, 2]), np.sin(P[:, 2])
        px = P[:, :1] + c[:, None] * cx - s[:, None] * cy
        py = P[:, 1:2] + s[:, None] * cx + c[:, None] * cy
        ref = np.stack((px, py), axis=-1).reshape(-1, 2)
        n = max(2, math.ceil(abs(dist) / 0.06) + 1)
        got = _footprint_along_arc(pose.x, pose.y, pose.theta,
                                   math.tan(steer) / F1TENTH.wheelbase, dist, n, m._cx, m._cy)
        assert np.array_equal(got, ref)


# -- deadlock: obstacles mapped under and beside a stopped car ---------------------------------
# Cells (base_link frame, m) of the indoor_loop campaign run with seed 209739 after a
# pose_jump fault: marked while odometry was off by ~0.4 m, at the right rear of the car,
# behind the laser (its blind sector), so no later scan clears them. The commanded arc (a
# gentle left turn) swings the tail into them and the mirrored reverse arc backs into them.
_STUCK_CELLS = [(-0.201, -0.187), (-0.152, -0.178), (-0.112, -0.120), (-0.103, -0.169),
                (-0.062, -0.111), (-0.054, -0.161), (-0.013, -0.103), (-0.004, -0.152),
                (0.004, -0.201), (0.036, -0.094), (0.045, -0.143)]


def _grid_world(cells, walls=(), res=0.05, extent=4.0):
    """A CollisionMap of the car's surroundings: single cells and rectangular walls."""
    n = int(2 * extent / res)
    occ = np.zeros((n, n), dtype=bool)
    for x, y in cells:
        occ[int((y + extent) // res), int((x + extent) // res)] = True
    for x0, y0, x1, y1 in walls:
        occ[int((y0 + extent) // res): int((y1 + extent) // res) + 1,
            int((x0 + extent) // res): int((x1 + extent) // res) + 1] = True
    blocked = inflate(occ, GridConfig().inflation_radius, res)
    return CollisionMap(blocked, occ, res, Pose2D(-extent, -extent, 0.0))


def _drive(world, v, seconds):
    m, car = AckermannMapper(), KinematicCar(Pose2D(0.0, 0.0, 0.0))
    speeds, clearances = [], []
    for k in range(int(seconds / DT)):
        cmd, _ = m.command(np.asarray(v, float), car.odom(k * DT), world, k * DT, DT)
        car.step(cmd, DT)
        speeds.append(cmd.speed)
        clearances.append(float(m._arc_clearances(car.pose, 0.0, 0.0, world, dense=True)[0]))
    return m, car, np.array(speeds), np.array(clearances)


def test_a_car_stalled_among_mapped_cells_escapes_along_a_free_arc_and_drives_on():
    """Commanded arc blocked, mirrored reverse blocked, another arc free: the car must not
    stand forever (it did: speed 0 for the rest of the run)."""
    world = _grid_world(_STUCK_CELLS, walls=[(-0.8, -0.65, -0.2, -0.45)])
    m, car, speeds, clr = _drive(world, [1.0, 0.19], 8.0)
    assert m.escapes >= 1
    assert car.pose.x > 1.0  # on its way to the attractor ahead
    assert speeds[-60:].min() > 0.5
    # never deeper into what it escapes from than the slack allows
    assert clr.min() >= clr[0] - m.config.escape_slack_m - 1e-9


def test_a_car_boxed_in_on_every_arc_stays_at_rest():
    # cells 0.03-0.04 m round the footprint (x -0.12 .. 0.46, |y| <= 0.155)
    ring = [(x, y) for x in np.arange(-0.16, 0.51, 0.05) for y in (-0.19, 0.19)]
    ring += [(x, y) for x in (-0.16, 0.50) for y in np.arange(-0.19, 0.2, 0.05)]
    m, car, speeds, _ = _drive(_grid_world(ring), [1.0, 0.19], 4.0)
    assert m.escapes == 0 and np.all(speeds == 0.0)
    assert math.hypot(car.pose.x, car.pose.y) < 1e-9



@pytest.mark.parametrize("case", ["escape", "boxed_in", "wall_ahead"])
def test_the_per_run_clearance_minima_give_the_generic_path_commands_bit_for_bit(case):
    world = {"escape": _grid_world(_STUCK_CELLS, walls=[(-0.8, -0.65, -0.2, -0.45)]),
             "boxed_in": _grid_world([(x, y) for x in np.arange(-0.16, 0.51, 0.05)
                                      for y in (-0.19, 0.19)]),
             "wall_ahead": _grid_world([], walls=[(0.9, -1.0, 1.0, 1.0)])}[case]
    v = [1.0, 0.19] if case != "wall_ahead" else [-0.2, 1.0]
    runs = []
    for free in (world, ClearanceOnly(world)):
        m, car = AckermannMapper(), KinematicCar(Pose2D(0.0, 0.0, 0.0))
        out = []
        for k in range(int(6.0 / DT)):
            cmd, rev = m.command(np.asarray(v, float), car.odom(k * DT), free, k * DT, DT)
            car.step(cmd, DT)
            out.append((cmd.speed, cmd.steering_angle, rev, m.escapes))
        runs.append(out)
    assert runs[0] == runs[1]
    rng = np.random.default_rng(9)
    m = AckermannMapper()
    for _ in range(300):
        pose = Pose2D(float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)),
                      float(rng.uniform(-4, 4)))
        steer = float(rng.uniform(-0.42, 0.42))
        dist = float(rng.choice([0.12, -0.12, 0.8, -0.8, 0.0, 0.06]))
        for dense in (False, True):
            assert m._arc_summary(pose, steer, dist, world, dense) == m._arc_summary(
                pose, steer, dist, ClearanceOnly(world), dense)
