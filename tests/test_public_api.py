"""What a script sees: Pose2D algebra, the schema command, the README's Python example."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

import sbamp_twin
from sbamp_twin.messages import Pose2D, wrap_angle
from sbamp_twin.metrics_report import RunMetricsReport

ROOT = Path(__file__).resolve().parents[1]
coords = st.floats(-50.0, 50.0)
angles = st.floats(-10.0, 10.0)
poses = st.builds(Pose2D, coords, coords, angles)


def close(a: Pose2D, b: Pose2D) -> bool:
    return (math.isclose(a.x, b.x, abs_tol=1e-9) and math.isclose(a.y, b.y, abs_tol=1e-9)
            and abs(wrap_angle(a.theta - b.theta)) < 1e-9)


def test_compose_places_a_child_pose_in_the_parent_frame() -> None:
    car = Pose2D(2.0, 1.0, math.pi / 2)
    lidar = Pose2D(0.275, 0.0, 0.0)  # ahead of base_link
    assert close(car.compose(lidar), Pose2D(2.0, 1.275, math.pi / 2))
    assert close(car.compose(Pose2D(0.0, 1.0, math.pi)), Pose2D(1.0, 1.0, -math.pi / 2))


def test_inverse_of_a_known_pose() -> None:
    assert close(Pose2D(1.0, 0.0, math.pi / 2).inverse(), Pose2D(0.0, 1.0, -math.pi / 2))


@given(poses)
def test_a_pose_composed_with_its_inverse_is_the_identity(p: Pose2D) -> None:
    assert close(p.compose(p.inverse()), Pose2D(0.0, 0.0, 0.0))
    assert close(p.inverse().compose(p), Pose2D(0.0, 0.0, 0.0))


@given(poses, poses, poses)
def test_compose_is_associative_and_matches_transform_points(a: Pose2D, b: Pose2D,
                                                            c: Pose2D) -> None:
    assert close(a.compose(b).compose(c), a.compose(b.compose(c)))
    xy = a.transform_points([[b.x, b.y]])[0]
    ab = a.compose(b)
    assert math.isclose(xy[0], ab.x, abs_tol=1e-9) and math.isclose(xy[1], ab.y, abs_tol=1e-9)


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sbamp_twin.cli", *args], capture_output=True,
                          text=True, timeout=120, cwd=cwd)


def test_schema_command_writes_a_schema_every_shipped_scenario_satisfies(tmp_path: Path) -> None:
    out = tmp_path / "scenario.schema.json"
    proc = cli("schema", str(out))
    assert proc.returncode == 0, proc.stderr
    schema = json.loads(out.read_text())
    assert "nominal_speed" in schema["properties"] and "source" not in schema["properties"]
    validator = jsonschema.Draft202012Validator(schema)
    for path in sorted((ROOT / "scenarios").glob("*.yaml")):
        errors = list(validator.iter_errors(yaml.safe_load(path.read_text())))
        assert not errors, (path.name, errors[0].message)
    # and it refuses what the loader refuses: an unknown field, a bool for a number
    assert list(validator.iter_errors({"name": "t", "track": "x", "duration_s": 1.0,
                                       "colour": "red"}))
    assert list(validator.iter_errors({"name": "t", "track": "x", "duration_s": True}))


def test_schema_command_prints_and_writes_the_metrics_schema() -> None:
    proc = cli("schema", "--metrics")
    assert proc.returncode == 0
    assert "collisions" in json.loads(proc.stdout)["properties"]


def test_the_root_exports_what_a_script_needs() -> None:
    for name in ("load_scenario", "Scenario", "run_scenario", "World", "StackConfig",
                 "GridConfig", "SbampConfig", "CarParams", "RunMetricsReport", "Centerline"):
        assert name in sbamp_twin.__all__ and getattr(sbamp_twin, name) is not None


@pytest.mark.slow
def test_the_readme_python_example_runs_and_reads_its_metrics(tmp_path: Path) -> None:
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, re.S)
    example = next(b for b in blocks if "run_scenario" in b)
    # From a directory of its own: the example names a built-in scenario, no repo path.
    proc = subprocess.run([sys.executable, "-c", example], capture_output=True, text=True,
                          timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "collisions" in proc.stdout


@pytest.mark.slow
def test_metrics_json_matches_its_typed_model(tmp_path: Path) -> None:
    scenario = sbamp_twin.load_scenario(ROOT / "scenarios" / "straightaway.yaml")
    result = sbamp_twin.run_scenario(scenario.with_overrides(duration_s=3.0), tmp_path,
                                     record=False)
    on_disk = RunMetricsReport.model_validate(json.loads((tmp_path / "metrics.json").read_text()))
    assert on_disk == result.report
    assert on_disk.arm == "sbamp" and on_disk.duration_s == pytest.approx(3.0)
    assert set(RunMetricsReport.model_fields) <= set(result.metrics) | {"policy"}
