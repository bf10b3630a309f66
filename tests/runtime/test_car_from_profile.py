"""The car profile is the one source of the car: the world builds the MJCF car to it and
the stack's CarParams (planner, controllers, safety layer) is derived from it."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import pytest
import yaml

from sbamp_twin.centerline import Centerline
from sbamp_twin.errors import ScenarioError
from sbamp_twin.messages import DriveCommand, Pose2D
from sbamp_twin.params import CarParams
from sbamp_twin.runtime.sim_runner import run_scenario
from sbamp_twin.runtime.stack import Stack
from sbamp_twin.scenario import load_scenario
from sbamp_twin.sim.car_profile import DEFAULT_PROFILE, load_profile
from sbamp_twin.sim.world import World

ROOT = Path(__file__).resolve().parents[2]
OPEN_FLOOR = ROOT / "tests" / "fixtures" / "open_floor.xml"  # one box at x = 28 m
LINE = Centerline.from_csv(ROOT / "models" / "tracks" / "corridor_5x2.csv")
BASE = "name: t\ntrack: corridor_5x2\nduration_s: 2.0\n"
# A longer, narrower car with less steering, a slower servo and weaker brakes than the
# default profile: every number differs from the default's.
MINE = {"wheelbase": 0.36, "length": 0.6, "width": 0.28, "track_width": 0.24,
        "footprint_x": 0.18, "lidar_x": 0.3, "lidar_z": 0.14}


def my_profile(tmp_path: Path) -> Path:
    raw = load_profile(DEFAULT_PROFILE).model_dump(mode="json")
    raw["name"] = "mine"
    raw["chassis"] = MINE
    raw["steering"].update(max_angle=0.35, max_rate=2.5)
    raw["drivetrain"].update(max_accel=5.0, max_decel=6.0, max_speed=8.0)
    path = tmp_path / "cars" / "mine.yaml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(yaml.safe_dump(raw))
    return path


def scenario_with(tmp_path: Path, profile: str, extra: str = ""):
    path = tmp_path / "s.yaml"
    path.write_text(BASE + f"world: {{profile: {profile}}}\n" + extra)
    return load_scenario(path)


def test_the_planner_controllers_and_safety_layer_use_the_profiles_car(tmp_path: Path):
    my_profile(tmp_path)
    sc = scenario_with(tmp_path, "cars/mine.yaml")  # relative to the scenario file
    cfg = sc.stack_config()
    assert cfg.car == sc.car == sc.world.car == load_profile(sc.world.profile).car_params()
    sbamp = Stack(cfg, LINE)
    pp = Stack(sc.with_overrides(arm="rrt_pure_pursuit").stack_config(), LINE)
    # planner: the grid's inflation and the waypoint offsets keep the car's half width off
    # walls; the speed profile plans with its drive and brake limits
    assert sbamp.mapper.config.car_half_width == sbamp.selector.config.car_half_width == 0.14
    fr = cfg.speed_profile
    for controller in (sbamp.controller, pp.controller):
        assert controller._limits.accel == pytest.approx(fr.accel_fraction * 5.0)
        assert controller._limits.brake == pytest.approx(fr.brake_fraction * 6.0)
    # controllers: the Ackermann maths on the car's wheelbase, its steering limits
    assert sbamp.controller.mapper.car.wheelbase == pp.controller.car.wheelbase == 0.36
    limiter = pp.controller.limiter
    out = limiter.apply(0.5, 0.4, 1.0, 1.0)  # a full second: only the clamps bind
    assert out.steering_angle == 0.35
    limiter.reset()
    assert limiter.apply(0.5, 0.4, 0.1, 0.1).steering_angle == pytest.approx(0.25)  # 2.5 rad/s
    # safety layer: steering, servo rate and drive limits, the lidar's place, AEB braking
    safety = sbamp.safety
    assert (safety.max_steer, safety.max_steer_rate, safety.max_accel) == (0.35, 2.5, 5.0)
    assert safety.lidar_x == 0.3 and sbamp._lidar_mount.x == 0.3
    s = sc.safety
    assert safety.aeb_threshold(6.0) == pytest.approx(
        s.aeb_latency_s + 6.0 / (2.0 * 6.0) + s.aeb_margin_s)
    # and they all differ from the default profile's
    default = load_scenario_text(tmp_path, BASE).stack_config().car
    assert default.wheelbase != 0.36 and default.max_steer != 0.35
    assert default.max_decel != 6.0 and default.lidar_x != 0.3


def load_scenario_text(tmp_path: Path, text: str):
    path = tmp_path / "plain.yaml"
    path.write_text(text)
    return load_scenario(path)


def test_the_f1tenth_gym_profile_gives_its_own_limits(tmp_path: Path):
    gym = scenario_with(tmp_path, "f1tenth_gym").stack_config().car
    nuc2 = load_scenario_text(tmp_path, BASE).stack_config().car
    assert (gym.mass, gym.max_accel, gym.max_decel) == (3.74, 9.51, 9.51)
    assert gym.max_lateral_accel == pytest.approx(1.0489 * 9.81)
    assert gym.lr == pytest.approx(0.17145, abs=1e-4)
    assert (nuc2.mass, nuc2.max_accel) == (3.54, 9.1)
    assert nuc2.max_lateral_accel == pytest.approx(6.214, abs=1e-3)  # its Pacejka peaks
    assert nuc2.lr == pytest.approx(0.145 / 0.307 * 0.3302, abs=1e-4)
    assert Stack(scenario_with(tmp_path, "f1tenth_gym").stack_config(), LINE).safety.max_accel \
        == 9.51


def test_the_world_builds_the_car_to_the_same_profile(tmp_path: Path):
    sc = scenario_with(tmp_path, str(my_profile(tmp_path)))
    world = World(OPEN_FLOOR, sc.world)
    assert world.config.car == sc.car
    m = world.model

    def body(name: str):
        return m.body_pos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "car/" + name)]

    assert tuple(body("front_left_knuckle")) == pytest.approx((0.36, 0.12, 0.05))
    assert tuple(body("rear_right_wheel")) == pytest.approx((0.0, -0.12, 0.05))
    assert tuple(m.site_pos[world.lidar_site]) == pytest.approx((0.3, 0.0, 0.14))
    chassis = world.chassis_geom
    assert tuple(m.geom_size[chassis][:2]) == pytest.approx((0.3, 0.14))
    assert m.geom_pos[chassis][0] == pytest.approx(0.18)
    # it turns on its own wheelbase: the kinematic yaw rate v tan(delta) / L at low speed
    world.reset(Pose2D(0.0, 0.0, 0.0))
    world.apply(DriveCommand(0.0, 0.8, 0.2))
    world.step(4000)
    assert world.twist().omega == pytest.approx(0.8 * math.tan(0.2) / 0.36, rel=0.05)
    world.apply(DriveCommand(0.0, 0.8, 0.5))
    world.step(1000)
    assert world.steering_angle == pytest.approx(0.35, abs=2e-3)  # its own steering limit


def test_a_run_drives_the_car_of_a_users_profile(tmp_path: Path):
    sc = scenario_with(tmp_path, str(my_profile(tmp_path)))
    sc = sc.with_overrides(duration_s=4.0, stop_at_end=False)
    metrics = run_scenario(sc, None).metrics
    assert metrics["collisions"] == 0
    assert metrics["distance_m"] > 2.0


def test_a_car_value_stated_in_the_scenario_must_equal_the_profiles(tmp_path: Path):
    with pytest.raises(ScenarioError) as info:
        load_scenario_text(tmp_path, BASE + "car: {max_steer: 0.3}\n")
    message = str(info.value)
    assert "'car.max_steer'" in message and DEFAULT_PROFILE in message
    assert "profile" in message and "\n" not in message
    same = load_scenario_text(tmp_path, BASE + "car: {width: 0.31}\n")  # agrees: fine
    assert same.car.width == 0.31


def test_changing_the_profile_of_a_scenario_derives_its_car_again(tmp_path: Path):
    sc = load_scenario_text(tmp_path, BASE)
    gym = sc.replace(world={"profile": "f1tenth_gym"})
    assert gym.car.max_accel == 9.51 and gym.stack_config().car == gym.car
    assert sc.with_overrides(seed=4).car == sc.car



def test_the_stack_defaults_are_the_f1tenth_gym_profiles_car():
    """``CarParams()`` (a stack built without a scenario) is f1tenth_gym's car, as its
    profile gives it: the two cannot drift apart."""
    gym = load_profile("f1tenth_gym").car_params()
    default = CarParams()
    for name in CarParams.model_fields:
        assert getattr(gym, name) == pytest.approx(getattr(default, name), rel=1e-4), name
