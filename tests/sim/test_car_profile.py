"""Car profiles: built-ins with their sources, a user's own file, clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sbamp_twin.scenario import load_scenario
from sbamp_twin.sim.car_profile import (
    DEFAULT_PROFILE,
    ProfileError,
    builtin_profiles,
    load_profile,
)
from sbamp_twin.sim.world import World, WorldConfig


def test_builtin_profiles_load_and_name_their_sources():
    assert {"forzaeth_nuc2", "f1tenth_gym"} <= set(builtin_profiles())
    nuc2 = load_profile(DEFAULT_PROFILE)
    assert (nuc2.tyres.front.B, nuc2.tyres.front.C, nuc2.tyres.front.D) == (4.7985, 2.164, 0.6502)
    assert nuc2.tyres.rear.B == 20.0 and nuc2.mass == 3.54 and nuc2.yaw_inertia == 0.05797
    assert nuc2.steering.time_constant == 0.158
    assert "race_stack" in nuc2.sources["tyres.front"]
    gym = load_profile("f1tenth_gym")
    assert gym.tyres.front.model == "linear" and gym.tyres.front.B == 4.718


def test_world_takes_the_profile_mass_and_cg(open_floor_xml: Path):
    world = World(open_floor_xml, WorldConfig(profile="f1tenth_gym"))
    root = world.base_body
    assert world.model.body_subtreemass[root] == pytest.approx(3.74)
    assert world.data.subtree_com[root][0] == pytest.approx(
        world.profile.lr, abs=1e-3)


def test_a_users_profile_file_drives_the_world(open_floor_xml: Path, tmp_path: Path):
    raw = load_profile(DEFAULT_PROFILE).model_dump(mode="json")
    raw["name"], raw["mass"] = "heavier", 4.5
    path = tmp_path / "car.yaml"
    path.write_text(yaml.safe_dump(raw))
    world = World(open_floor_xml, WorldConfig(profile=str(path)))
    assert world.model.body_subtreemass[world.base_body] == pytest.approx(4.5)


def test_a_scenario_names_its_profile_in_the_world_section(tmp_path: Path):
    path = tmp_path / "s.yaml"
    path.write_text("name: t\ntrack: corridor_5x2\nduration_s: 1.0\n"
                    "world: {profile: f1tenth_gym}\n")
    assert load_scenario(path).world.profile == "f1tenth_gym"
    (tmp_path / "cars").mkdir()
    (tmp_path / "cars" / "mine.yaml").write_text(load_profile(DEFAULT_PROFILE).to_yaml())
    path.write_text("name: t\ntrack: corridor_5x2\nduration_s: 1.0\n"
                    "world: {profile: cars/mine.yaml}\n")
    assert load_scenario(path).world.profile == str(tmp_path / "cars" / "mine.yaml")


def test_a_scenario_naming_an_unknown_profile_fails_at_load_with_the_field_named(
        tmp_path: Path):
    from sbamp_twin.errors import ScenarioError

    path = tmp_path / "s.yaml"
    path.write_text("name: t\ntrack: corridor_5x2\nduration_s: 1.0\nworld: {profile: nope}\n")
    with pytest.raises(ScenarioError, match=r"field 'world.profile'.*no such built-in profile"):
        load_scenario(path)


def test_bad_profiles_fail_with_the_field_named(tmp_path: Path):
    with pytest.raises(ProfileError, match="no such built-in profile"):
        load_profile("nope")
    raw = load_profile(DEFAULT_PROFILE).model_dump(mode="json")
    raw["tyres"]["front"]["D"] = -1.0
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ProfileError, match=r"field 'tyres.front.D'"):
        load_profile(path)
    raw = load_profile(DEFAULT_PROFILE).model_dump(mode="json")
    raw["sources"]["tyres.middle"] = "?"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ProfileError, match="sources"):
        load_profile(path)


def test_a_chassis_that_does_not_hold_together_fails_with_the_field_named(tmp_path: Path):
    raw = load_profile(DEFAULT_PROFILE).model_dump(mode="json")
    raw["chassis"] = {"wheelbase": 0.7}  # longer than the 0.58 m footprint
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ProfileError, match=r"field 'chassis': both axles must lie inside"):
        load_profile(path)
    raw["chassis"] = {"wheelbase": 0.15, "track_width": 0.3}
    raw["steering"]["max_angle"] = 0.8  # the inner wheel would turn past 90 deg
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ProfileError, match="inner front wheel"):
        load_profile(path)
