"""One typed configuration tree: shared values are stated once and every module reads them."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sbamp_twin.centerline import Centerline
from sbamp_twin.errors import ScenarioError
from sbamp_twin.runtime.config import StackConfig
from sbamp_twin.runtime.stack import Stack
from sbamp_twin.scenario import Scenario, load_scenario
from sbamp_twin.sim.car_profile import DEFAULT_PROFILE, load_profile

ROOT = Path(__file__).resolve().parents[1]
BASE = "name: t\ntrack: corridor_5x2\nduration_s: 2.0\n"
LINE = Centerline.from_csv(ROOT / "models" / "tracks" / "corridor_5x2.csv")


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def speeds_of_every_module(sc: Scenario) -> dict[str, float]:
    """The cruise speed each module of both arms actually uses."""
    sbamp = Stack(sc.with_overrides(arm="sbamp").stack_config(), LINE)
    pp = Stack(sc.with_overrides(arm="rrt_pure_pursuit").stack_config(), LINE)
    return {
        "sbamp": sbamp.controller.config.nominal_speed,
        "sbamp demos": sbamp.controller._demos.nominal_speed,
        "ackermann mapper": sbamp.controller.mapper.config.nominal_speed,
        "ackermann limiter": sbamp.controller.mapper.limiter.v_max,
        "pure pursuit": pp.controller.config.nominal_speed,
        "pure pursuit limiter": pp.controller.limiter.v_max,
        "stack": sbamp.config.nominal_speed,
    }


@pytest.mark.parametrize("section", ["", "controller", "ackermann", "pure_pursuit"])
def test_nominal_speed_set_anywhere_changes_it_for_every_module(tmp_path: Path,
                                                                section: str) -> None:
    text = BASE + (f"{section}:\n  nominal_speed: 2.5\n" if section else "nominal_speed: 2.5\n")
    sc = load_scenario(write(tmp_path, text))
    assert sc.nominal_speed == 2.5
    assert speeds_of_every_module(sc) == dict.fromkeys(speeds_of_every_module(sc), 2.5)


def test_nominal_speed_changed_in_python_or_by_a_sweep_path_changes_it_everywhere() -> None:
    sc = load_scenario(ROOT / "scenarios" / "exp2_tight_corner.yaml")
    for changed in (sc.with_overrides(nominal_speed=1.7),
                    sc.with_path_value("controller.nominal_speed", 1.7),
                    sc.with_path_value("pure_pursuit.nominal_speed", 1.7)):
        assert set(speeds_of_every_module(changed).values()) == {1.7}
    assert StackConfig(nominal_speed=1.7).ackermann.nominal_speed == 1.7
    assert StackConfig(nominal_speed=1.7).replace(nominal_speed=0.5).controller.nominal_speed == 0.5


def test_control_rate_and_car_width_are_derived(tmp_path: Path) -> None:
    wide = load_profile(DEFAULT_PROFILE).model_dump(mode="json")
    wide["chassis"]["width"] = 0.4
    write(tmp_path, yaml.safe_dump(wide), "wide.yaml")
    sc = load_scenario(write(tmp_path, BASE + "rates: {control_hz: 100.0}\n"
                                       "world: {profile: wide.yaml}\n"))
    assert sc.car.width == 0.4
    assert sc.controller.control_rate_hz == sc.pure_pursuit.control_rate_hz == 100.0
    assert sc.grid.car_half_width == sc.waypoint.car_half_width == 0.2
    assert sc.world.car == sc.car
    assert sc.controller.ackermann == sc.ackermann


@pytest.mark.parametrize(
    ("text", "first", "second"),
    [
        ("controller: {nominal_speed: 2.5}\nackermann: {nominal_speed: 1.0}\n",
         "controller.nominal_speed", "ackermann.nominal_speed"),
        ("nominal_speed: 1.0\npure_pursuit: {nominal_speed: 2.0}\n",
         "nominal_speed", "pure_pursuit.nominal_speed"),
        ("rates: {control_hz: 60.0}\ncontroller: {control_rate_hz: 100.0}\n",
         "rates.control_hz", "controller.control_rate_hz"),
        ("car: {width: 0.31}\ngrid: {car_half_width: 0.2}\n", "car.width", "grid.car_half_width"),
        ("rates: {physics_dt: 0.001}\nworld: {physics_dt: 0.002}\n",
         "rates.physics_dt", "world.physics_dt"),
        ("ackermann: {heading_gain: 3.0}\ncontroller: {ackermann: {heading_gain: 2.0}}\n",
         "controller.ackermann", "ackermann"),
    ],
)
def test_conflicting_values_name_both_fields(tmp_path: Path, text: str, first: str,
                                             second: str) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, BASE + text))
    message = str(info.value)
    assert f"'{first}'" in message and f"'{second}'" in message and "\n" not in message


def test_conflicting_speeds_exit_2_on_the_command_line(tmp_path: Path) -> None:
    path = write(tmp_path, BASE + "controller: {nominal_speed: 2.5}\n"
                                  "ackermann: {nominal_speed: 1.0}\n")
    proc = subprocess.run([sys.executable, "-m", "sbamp_twin.cli", "run", str(path),
                           "--out", str(tmp_path / "o")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert "controller.nominal_speed" in lines[0] and "ackermann.nominal_speed" in lines[0]
    assert not (tmp_path / "o").exists()


def test_numbers_must_be_finite_and_in_range(tmp_path: Path) -> None:
    for text, field in [("start: {x: .nan, y: 0.0}\n", "start.x"),
                        ("planner: {max_iterations: -1}\n", "planner.max_iterations"),
                        ("latency: {fixed_s: 1.0e9}\n", "latency.fixed_s"),
                        ("lidar: {rate_hz: 0.01}\n", "lidar.rate_hz"),
                        ("start_s: 1.0e9\n", "start_s"),
                        ("car: {mass: -1.0}\n", "car.mass"),
                        ("grid: {resolution: 1.0e6}\n", "grid.resolution"),
                        ("disturbances:\n  - {kind: teleport, at: 1.0, dy: 1000.0}\n",
                         "disturbances.0.dy"),
                        ("disturbances:\n  - {kind: push, at: 1.0, impulse: [.inf, 0.0]}\n",
                         "disturbances.0.impulse.0"),
                        ("grid: {inflation_margin: true}\n", "grid.inflation_margin"),
                        ("hardware: {scan_topc: /scan}\n", "hardware.scan_topc")]:
        with pytest.raises(ScenarioError, match=f"'{field}'"):
            load_scenario(write(tmp_path, BASE + text))


def test_default_tree_agrees_with_itself() -> None:
    """Module defaults equal the canonical defaults, so nothing stated means no conflict."""
    sc = Scenario(name="t", track="corridor_5x2", duration_s=1.0)
    assert sc.grid.car_half_width == sc.waypoint.car_half_width == sc.car.half_width
    assert sc.controller.nominal_speed == sc.ackermann.nominal_speed == sc.nominal_speed
    assert sc.pure_pursuit.nominal_speed == sc.nominal_speed
    assert sc.controller.control_rate_hz == sc.rates.control_hz
    assert sc.world.physics_dt == sc.rates.physics_dt
    assert sc.odometry.rate_hz == sc.rates.odometry_hz


def test_paths_are_relative_to_the_scenario_file(tmp_path: Path) -> None:
    """A scenario in another directory names the track beside it; it loads from any cwd."""
    where = tmp_path / "elsewhere" / "study"
    (where / "maps").mkdir(parents=True)
    shutil.copy(ROOT / "models" / "tracks" / "corridor_5x2.xml", where / "maps" / "hall.xml")
    shutil.copy(ROOT / "models" / "tracks" / "corridor_5x2.csv", where / "maps" / "line.csv")
    path = write(where, "name: rel\ntrack: maps/hall.xml\ncenterline: maps/line.csv\n"
                        "duration_s: 1.0\nrecord: {rerun: false, mcap: false}\n")
    sc = load_scenario(path)
    assert Path(sc.track) == where / "maps" / "hall.xml"
    assert sc.centerline == where / "maps" / "line.csv"
    out = tmp_path / "out"
    cwd = tmp_path / "somewhere_else"
    cwd.mkdir()
    proc = subprocess.run([sys.executable, "-m", "sbamp_twin.cli", "run",
                           str(Path("..") / "elsewhere" / "study" / "s.yaml"), "--out", str(out)],
                          capture_output=True, text=True, timeout=300, cwd=cwd)
    assert proc.returncode == 0, proc.stderr
    assert (out / "metrics.json").is_file()
