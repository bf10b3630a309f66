"""Behaviour of the simulated world: the car's dynamics, collisions, disturbances."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sbamp_twin.errors import SimulationUnstableError, TrackError, UserInputError
from sbamp_twin.messages import DriveCommand, Pose2D
from sbamp_twin.params import F1TENTH
from sbamp_twin.sim.world import CAR_XML, World, WorldConfig

L = F1TENTH.wheelbase
TRACKS = Path(__file__).resolve().parents[2] / "models" / "tracks"


def drive(world: World, speed: float, steer: float, seconds: float) -> None:
    world.apply(DriveCommand(world.time, speed, steer))
    world.step(round(seconds / world.config.physics_dt))


def fit_circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares (Kasa) circle through (N, 2) points: centre, radius."""
    a = np.column_stack((2.0 * xy, np.ones(len(xy))))
    b = (xy**2).sum(axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(a, b, rcond=None)
    return np.array([cx, cy]), math.sqrt(c + cx * cx + cy * cy)


# -- the car model ----------------------------------------------------------------------
def test_car_model_has_f1tenth_mass_inertia_and_geometry():
    m = mujoco.MjModel.from_xml_path(str(CAR_XML))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base_link")
    assert m.body_subtreemass[root] == pytest.approx(F1TENTH.mass, abs=1e-9)
    cg = d.subtree_com[root]
    assert cg[0] == pytest.approx(F1TENTH.lr, abs=1e-3)
    # Yaw inertia of the whole car about its CG (parallel-axis sum over bodies).
    izz = 0.0
    for b in range(1, m.nbody):
        rot = d.ximat[b].reshape(3, 3)
        inertia = rot @ np.diag(m.body_inertia[b]) @ rot.T
        r = d.xipos[b] - cg
        izz += inertia[2, 2] + m.body_mass[b] * (r[0] ** 2 + r[1] ** 2)
    assert izz == pytest.approx(F1TENTH.yaw_inertia, rel=0.02)
    front = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "front_left_knuckle")
    assert d.xpos[front][0] - d.xpos[root][0] == pytest.approx(L, abs=1e-9)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "lidar")
    assert tuple(m.site_pos[site]) == pytest.approx((F1TENTH.lidar_x, 0.0, F1TENTH.lidar_z))
    chassis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "chassis")
    assert 2 * m.geom_size[chassis][0] == pytest.approx(F1TENTH.length)
    assert 2 * m.geom_size[chassis][1] == pytest.approx(F1TENTH.width)


def test_car_geoms_never_collide_with_each_other():
    m = mujoco.MjModel.from_xml_path(str(CAR_XML))
    car = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0]
    for i in car:
        for j in car:
            assert not (m.geom_contype[i] & m.geom_conaffinity[j])


# -- driving ----------------------------------------------------------------------------
@pytest.mark.parametrize("track", ["fixture", "straightaway"])
def test_car_reaches_1mps_on_a_straight_and_holds_it_within_5_percent(
    straight_xml: Path, track: str
):
    xml = straight_xml if track == "fixture" else TRACKS / "straightaway.xml"
    world = World(xml, start=Pose2D(0.0, 0.0, 0.0))
    drive(world, 1.0, 0.0, 1.0)
    speeds = []
    for _ in range(300):  # 3 s sampled every 10 ms
        world.step(10)
        speeds.append(world.speed)
    assert np.all(np.abs(np.array(speeds) - 1.0) <= 0.05)
    assert abs(world.pose().y) < 0.01 and abs(world.pose().theta) < 0.01
    assert world.collision_count == 0


@pytest.mark.parametrize("delta", [0.1, 0.25, 0.4189, -0.4])
def test_steady_turning_radius_matches_the_bicycle_model(open_floor_xml: Path, delta: float):
    world = World(open_floor_xml, start=Pose2D(0.0, 0.0, 0.0))
    drive(world, 1.0, delta, 2.0)  # settle into the steady turn
    xy = []
    for _ in range(200):  # 2 s of the steady circle
        world.step(10)
        xy.append(world.pose().xy)
    _, radius = fit_circle(np.array(xy))
    expected = L / math.tan(abs(delta))
    assert radius == pytest.approx(expected, rel=0.10)
    # Turning the right way: yaw rate has the sign of the steering angle.
    assert math.copysign(1.0, world.twist().omega) == math.copysign(1.0, delta)


def test_steering_never_exceeds_its_limits_in_angle_or_rate(open_floor_xml: Path):
    world = World(open_floor_xml)
    dt = world.config.physics_dt
    lo, hi = world.model.jnt_range[world.model.joint("car/front_left_steer").id]
    last, widest = world.setpoints[1], 0.0
    for k in range(4):  # bang-bang commands far beyond the limit
        world.apply(DriveCommand(world.time, 1.0, 2.0 if k % 2 == 0 else -2.0))
        for _ in range(1500):  # long enough for the servo's first-order lag (0.158 s)
            world.step()
            steer = world.setpoints[1]
            assert abs(steer - last) <= world.config.max_steer_rate * dt + 1e-12
            last = steer
            assert abs(steer) <= F1TENTH.max_steer + 1e-12
            assert abs(world.steering_angle) <= F1TENTH.max_steer + 2e-3
            left, right = world.wheel_angles
            assert lo - 1e-3 <= left <= hi + 1e-3 and lo - 1e-3 <= right <= hi + 1e-3
            widest = max(widest, abs(left), abs(right))
    assert widest > 0.49  # full lock (inner wheel 0.4955 rad) was reached


@pytest.mark.parametrize("delta", [0.3, -0.3])
def test_ackermann_inner_wheel_turns_more_than_the_outer(open_floor_xml: Path, delta: float):
    world = World(open_floor_xml)
    drive(world, 0.5, delta, 1.5)  # > 5 steering time constants (0.158 s)
    left, right = world.wheel_angles
    inner, outer = (left, right) if delta > 0 else (right, left)
    assert abs(inner) > abs(outer) > 0.0
    ht = 0.5 * F1TENTH.track_width
    radius = L / math.tan(abs(delta))
    assert abs(inner) == pytest.approx(math.atan(L / (radius - ht)), abs=2e-3)
    assert abs(outer) == pytest.approx(math.atan(L / (radius + ht)), abs=2e-3)
    assert world.steering_angle == pytest.approx(delta, abs=2e-3)


def test_same_commands_give_bit_identical_trajectories(corridor_xml: Path):
    def run() -> list[tuple[float, float, float]]:
        world = World(corridor_xml, start=Pose2D(0.6, 0.0, 0.1))
        out = []
        for k in range(40):
            world.apply(DriveCommand(world.time, 1.5, 0.3 * math.sin(0.3 * k)))
            world.step(25)
            p = world.pose()
            out.append((p.x, p.y, p.theta))
        return out

    assert run() == run()


# -- collisions and clearance -----------------------------------------------------------
def test_driving_into_a_wall_counts_one_collision(corridor_xml: Path):
    world = World(corridor_xml, start=Pose2D(3.0, 0.0, 0.0))
    drive(world, 1.5, 0.0, 0.5)
    assert world.collision_count == 0 and not world.in_collision()
    drive(world, 1.5, 0.0, 2.5)  # the end wall is at x = 5; keep pushing against it
    assert world.in_collision()
    assert world.collision_count == 1
    front = world.pose().x + F1TENTH.lr + 0.5 * F1TENTH.length
    assert front == pytest.approx(5.0, abs=0.02)


def test_clearance_is_the_distance_from_chassis_to_nearest_wall(corridor_xml: Path):
    world = World(corridor_xml, start=Pose2D(2.0, 0.0, 0.0))
    world.step(200)  # settle on the tyres
    assert world.clearance() == pytest.approx(1.0 - 0.5 * F1TENTH.width, abs=2e-3)
    world.spawn_obstacle("post", "cylinder", Pose2D(2.1, -0.6, 0.0), (0.1, 0.1))
    assert world.clearance() == pytest.approx(0.6 - 0.5 * F1TENTH.width - 0.1, abs=2e-3)
    world.step(20)  # near, but not touching: the resized geom, not its compiled size, counts
    assert not world.in_collision() and world.collision_count == 0


def test_static_walls_are_read_from_the_track(corridor_xml: Path):
    walls = {w.name: w for w in World(corridor_xml).static_walls()}
    assert set(walls) == {"wall_left", "wall_right", "wall_start", "wall_end"}
    left = walls["wall_left"]
    assert left.shape == "box"
    assert (left.pose.x, left.pose.y) == pytest.approx((2.5, 1.05))
    assert left.half_extents == pytest.approx((2.6, 0.05))


# -- disturbances -----------------------------------------------------------------------
def test_teleport_moves_and_rotates_about_base_link_keeping_body_velocity(straight_xml: Path):
    world = World(straight_xml, start=Pose2D(0.0, 0.0, 0.0))
    drive(world, 1.0, 0.0, 1.5)
    before, twist = world.pose(), world.twist()
    world.teleport(0.5, 1.0, math.pi / 2)
    after = world.pose()
    assert (after.x, after.y) == pytest.approx((before.x + 0.5, before.y + 1.0), abs=1e-9)
    assert after.theta == pytest.approx(before.theta + math.pi / 2, abs=1e-9)
    assert world.twist().vx == pytest.approx(twist.vx, abs=1e-9)
    world.step()
    moved = world.pose()
    assert moved.y - after.y == pytest.approx(twist.vx * world.config.physics_dt, rel=0.05)
    # The laser frame went with the car at once.
    assert world.laser_pose().y == pytest.approx(after.y + F1TENTH.lidar_x, abs=1e-3)


def test_teleport_can_stop_the_car(straight_xml: Path):
    world = World(straight_xml, WorldConfig(keep_velocity_on_teleport=False))
    drive(world, 1.0, 0.0, 1.0)
    world.teleport(0.0, 0.0, 0.5)
    assert world.twist().vx == 0.0


def test_teleport_into_a_wall_is_a_collision_on_the_next_step(corridor_xml: Path):
    world = World(corridor_xml, start=Pose2D(2.0, 0.0, 0.0))
    world.step(50)
    world.teleport(0.0, 0.9, 0.0)  # chassis edge now at y = 1.055: inside the left wall
    world.step()
    assert world.in_collision() and world.collision_count == 1


def test_push_changes_the_car_momentum_by_the_impulse(open_floor_xml: Path):
    world = World(open_floor_xml)
    world.step(200)
    mass, yaw_inertia = world.profile.mass, world.profile.yaw_inertia
    world.push((0.0, 0.1 * mass))  # 0.1 m/s sideways
    root = world.base_body
    mujoco.mj_subtreeVel(world.model, world.data)
    assert world.data.subtree_linvel[root][1] == pytest.approx(0.1, rel=1e-3)
    world.push((0.0, 0.0), angular_impulse=yaw_inertia)  # 1 rad/s of yaw
    assert world.twist().omega == pytest.approx(1.0, rel=0.1)


def test_spawned_obstacle_collides_on_the_next_step(corridor_xml: Path):
    world = World(corridor_xml, start=Pose2D(1.0, 0.0, 0.0))
    world.step(50)
    assert not world.in_collision()
    world.spawn_obstacle("crate", "box", Pose2D(1.5, 0.0, 0.3), (0.1, 0.1))
    world.step()
    assert world.in_collision() and world.collision_count == 1
    world.remove_obstacle("crate")
    world.step(2)
    assert not world.in_collision()


def test_obstacles_spawn_move_and_remove_by_name(corridor_xml: Path):
    world = World(corridor_xml, WorldConfig(obstacle_slots=2))
    world.spawn_obstacle("a", "box", Pose2D(3.0, 0.5, 0.0), (0.2, 0.1))
    world.spawn_obstacle("b", "cylinder", Pose2D(4.0, -0.5, 0.0), (0.15, 0.99))
    assert {o.name for o in world.obstacles()} == {"a", "b"}
    assert next(o for o in world.obstacles() if o.name == "b").half_extents == (0.15, 0.15)
    with pytest.raises(UserInputError, match="slots"):
        world.spawn_obstacle("c", "box", Pose2D(1.0, 0.0, 0.0), (0.1, 0.1))
    with pytest.raises(UserInputError, match="exists"):
        world.spawn_obstacle("a", "box", Pose2D(1.0, 0.0, 0.0), (0.1, 0.1))
    moved = world.move_obstacle("a", Pose2D(2.0, 0.0, 1.0))
    assert moved.pose == Pose2D(2.0, 0.0, 1.0)
    world.remove_obstacle("a")
    assert [o.name for o in world.obstacles()] == ["b"]
    with pytest.raises(UserInputError, match="no obstacle"):
        world.move_obstacle("a", Pose2D(0.0, 0.0, 0.0))
    with pytest.raises(UserInputError, match="shape"):
        world.spawn_obstacle("d", "cone", Pose2D(1.0, 0.0, 0.0), (0.1, 0.1))
    with pytest.raises(UserInputError, match="half extents"):
        world.spawn_obstacle("d", "box", Pose2D(1.0, 0.0, 0.0), (3.0, 0.1))


def test_reset_puts_the_car_at_rest_and_keeps_obstacles(corridor_xml: Path):
    world = World(corridor_xml, start=Pose2D(1.0, 0.0, 0.0))
    world.spawn_obstacle("a", "box", Pose2D(3.0, 0.5, 0.0), (0.2, 0.1))
    drive(world, 1.0, 0.2, 0.5)
    world.reset(Pose2D(2.0, -0.3, 0.5))
    assert world.pose() == Pose2D(2.0, -0.3, pytest.approx(0.5))
    assert world.time == 0.0 and world.step_count == 0 and world.speed == 0.0
    assert [o.name for o in world.obstacles()] == ["a"]
    slot = world.model.body("obstacle_0").mocapid[0]
    assert tuple(world.data.mocap_pos[slot][:2]) == (3.0, 0.5)


# -- errors -----------------------------------------------------------------------------
def test_missing_track_file_raises_a_track_error(tmp_path: Path):
    with pytest.raises(TrackError, match="not found"):
        World(tmp_path / "nope.xml")


def test_track_without_a_floor_raises_a_track_error(tmp_path: Path):
    bad = tmp_path / "nofloor.xml"
    bad.write_text('<mujoco><worldbody><geom name="wall_a" type="box" size="1 1 1"/>'
                   "</worldbody></mujoco>")
    with pytest.raises(TrackError, match="floor"):
        World(bad)


def test_non_finite_command_is_rejected(corridor_xml: Path):
    with pytest.raises(ValueError, match="finite"):
        World(corridor_xml).apply(DriveCommand(0.0, math.nan, 0.0))


def test_car_params_override_limits_and_must_match_the_model_geometry(open_floor_xml: Path):
    gentle = F1TENTH.replace(max_steer=0.2)
    world = World(open_floor_xml, car=gentle)
    drive(world, 0.5, 0.4, 0.5)
    assert world.setpoints[1] == pytest.approx(0.2)
    with pytest.raises(UserInputError, match="wheelbase"):
        World(open_floor_xml, car=F1TENTH.replace(wheelbase=0.4))


def test_an_unstable_simulation_stops_the_run_instead_of_restarting_the_car(
        open_floor_xml: Path, caplog: pytest.LogCaptureFixture):
    # An angular impulse of 100 N m s (the push's range) spins the 3.7 kg car at ~2,000
    # rad/s: MuJoCo meets huge accelerations and resets the state to the initial pose.
    world = World(open_floor_xml, start=Pose2D(1.0, 0.0, 0.0))
    world.step(100)
    world.push((0.0, 0.0), angular_impulse=100.0)
    with pytest.raises(SimulationUnstableError, match=r"unstable before t=0\.1\d\d s"):
        world.step(50)
    # ... and MuJoCo's own warning is not printed beside that error (one line for the user)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    world.reset(Pose2D(1.0, 0.0, 0.0))  # a reset world runs again
    world.step(10)


def test_world_alone_logs_mujoco_warnings_instead_of_writing_mujoco_log_txt(tmp_path: Path):
    # st.World without the CLI or a track loader: MuJoCo's default handler would write
    # MUJOCO_LOG.TXT into the working directory and print to stdout
    import os
    import subprocess
    import sys

    code = (
        "import logging, sys\n"
        "logging.basicConfig(level=logging.WARNING, stream=sys.stderr)\n"
        "import mujoco\n"
        "from sbamp_twin.sim.world import World\n"
        "assert mujoco.get_mju_user_warning() is not None\n"
        "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/>"
        "<geom size=\".1\"/></body></worldbody></mujoco>')\n"
        "d = mujoco.MjData(m)\n"
        "d.qvel[:] = 1e30  # a warning: huge velocity (MuJoCo resets the state)\n"
        "mujoco.mj_step(m, d)\n"
        "assert d.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number == 1\n"
    )
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(root), "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert "WARNING" not in proc.stdout
