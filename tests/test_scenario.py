"""Scenario files validate on load and bad input gives one line naming the field."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sbamp_twin.errors import ScenarioError
from sbamp_twin.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))

GOOD = """\
name: t
track: corridor_5x2
duration_s: 2.0
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_shipped_scenario_validates(path: Path) -> None:
    sc = load_scenario(path)
    assert sc.name == path.stem
    assert sc.duration_s > 0


def test_defaults_fill_in_a_minimal_file(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, GOOD))
    assert sc.arm == "sbamp"
    assert sc.rates.control_hz >= 60
    assert sc.record.rerun and sc.record.mcap


@pytest.mark.parametrize(
    ("text", "field", "reason"),
    [
        (GOOD + "colour: red\n", "colour", "unknown field"),
        (GOOD.replace("2.0", "-1.0"), "duration_s", "greater than 0"),
        (GOOD.replace("2.0", "soon"), "duration_s", "number"),
        ("name: t\nduration_s: 2.0\n", "track", "missing"),
        (GOOD + "arm: magic\n", "arm", "sbamp"),
        (GOOD + "planner:\n  warp_drive: 3\n", "planner.warp_drive", "unknown field"),
        (GOOD + "disturbances:\n  - kind: teleport\n    at: 1.0\n    dz: 3\n",
         "disturbances.0.dz", "unknown field"),
        (GOOD + "disturbances:\n  - kind: levitate\n    at: 1.0\n", "disturbances.0", "kind"),
        # fault fields are as strict as every other number: no booleans, no quoted numbers
        (GOOD + "disturbances:\n  - {kind: weak_motor, at: 1, duration_s: true, strength: 0.5}\n",
         "disturbances.0.duration_s", "valid number"),
        (GOOD + "disturbances:\n  - {kind: lidar_blackout, at: '1', duration_s: 1}\n",
         "disturbances.0.at", "valid number"),
        (GOOD + "disturbances:\n  - {kind: fault_campaign, count: 3, translation_m: [true, 1]}\n",
         "disturbances.0.translation_m.0", "valid number"),
        # obstacle names are followed in the order the disturbances fire
        (GOOD + "disturbances:\n"
         "  - {kind: move_obstacle, at: 1, name: ghost, pose: {x: 1, y: 0}}\n",
         "disturbances.0.name", "no obstacle of that name exists then"),
        (GOOD + "disturbances:\n"
         "  - {kind: remove_obstacle, at: 2.5, name: b}\n"
         "  - {kind: spawn_obstacle, at: 2.0, name: b, pose: {x: 1, y: 0}}\n"
         "  - {kind: remove_obstacle, at: 3.0, name: b}\n",
         "disturbances.2.name", "remove_obstacle 'b' at 3 s: no obstacle"),
        (GOOD + "disturbances:\n"
         "  - {kind: spawn_obstacle, at: 1, name: a, pose: {x: 1, y: 0}}\n"
         "  - {kind: spawn_obstacle, at: 1, name: a, pose: {x: 2, y: 0}}\n",
         "disturbances.1.name", "exists already"),
        (GOOD + "world: {obstacle_slots: 1}\ndisturbances:\n"
         "  - {kind: spawn_obstacle, at: 1, name: a, pose: {x: 1, y: 0}}\n"
         "  - {kind: spawn_obstacle, at: 2, name: b, pose: {x: 2, y: 0}}\n",
         "disturbances.1.name", "all 1 obstacle slots are in use"),
        (GOOD + "disturbances:\n"
         "  - {kind: spawn_obstacle, at: 1, name: a, size: [2.5, 0.1], pose: {x: 1, y: 0}}\n",
         "disturbances.0.size", "world.max_obstacle_half_extent"),
    ],
)
def test_malformed_fields_are_named(tmp_path: Path, text: str, field: str, reason: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message
    assert f"'{field}'" in message
    assert reason in message
    assert "\n" not in message


def test_module_override_type_is_checked(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD + "grid:\n  resolution: fine\n")
    with pytest.raises(ScenarioError, match=r"grid\.resolution.*number"):
        load_scenario(path)


def test_not_yaml_and_missing_file_are_user_errors(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.yaml")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(write(tmp_path, "name: [unclosed\n"))


def test_path_override_replaces_one_nested_value() -> None:
    sc = load_scenario(ROOT / "scenarios" / "exp1_lateral_teleport.yaml")
    changed = sc.with_path_value("disturbances.0.dy", 2.65)
    assert changed.disturbances[0].dy == pytest.approx(2.65)
    assert sc.disturbances[0].dy == pytest.approx(2.25)
    with pytest.raises(ScenarioError, match="does not exist"):
        sc.with_path_value("disturbances.0.nothing", 1.0)


@pytest.mark.parametrize(
    "text",
    [GOOD + "colour: red\n", GOOD.replace("2.0", "-1.0"), "name: t\nduration_s: 2.0\n",
     GOOD.replace("corridor_5x2", "no_such_track")],
    ids=["unknown-field", "negative-duration", "missing-track", "unknown-track"],
)
def test_cli_exits_2_with_one_line_and_no_traceback(tmp_path: Path, text: str) -> None:
    path = write(tmp_path, text)
    proc = subprocess.run(
        [sys.executable, "-m", "sbamp_twin.cli", "run", str(path), "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error:")
