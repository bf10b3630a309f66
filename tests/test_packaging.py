"""The package installs anywhere: a built wheel carries the car and the tracks, and runs a
scenario from a directory that has nothing to do with the repository."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from setuptools import find_packages

from tests.source_copy import BuiltWheel, clean_env

ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_subpackage_is_listed_for_the_wheel() -> None:
    listed = set(_pyproject()["tool"]["setuptools"]["packages"])
    found = set(find_packages(str(ROOT), include=["sbamp_twin*"]))
    missing = found - listed
    assert not missing, (
        f"add {sorted(missing)} to [tool.setuptools] packages in pyproject.toml, or the "
        "wheel ships without them")
    # the mapped data packages, nothing stale
    assert listed - found == {"sbamp_twin.models", "sbamp_twin.scenarios"}


def test_every_model_file_is_matched_by_the_package_data_globs() -> None:
    globs = _pyproject()["tool"]["setuptools"]["package-data"]["sbamp_twin.models"]
    suffixes = {g.rsplit("*", 1)[1] for g in globs}
    data = [p for p in (ROOT / "models").rglob("*")
            if p.is_file() and p.suffix != ".py" and "__pycache__" not in p.parts]
    assert data
    unshipped = [str(p.relative_to(ROOT)) for p in data if p.suffix not in suffixes]
    assert not unshipped, f"model files the wheel would leave out: {unshipped}"


def test_every_scenario_file_is_shipped_as_package_data() -> None:
    project = _pyproject()["tool"]["setuptools"]
    assert project["package-dir"]["sbamp_twin.scenarios"] == "scenarios"
    globs = project["package-data"]["sbamp_twin.scenarios"]
    files = [p for p in (ROOT / "scenarios").iterdir() if p.is_file()]
    assert files
    unshipped = [p.name for p in files if not any(p.match(g) for g in globs)]
    assert not unshipped, f"scenario files the wheel would leave out: {unshipped}"


@pytest.mark.slow
def test_wheel_installs_in_a_fresh_venv_and_runs_a_scenario_from_anywhere(
        tmp_path: Path, built_wheel: BuiltWheel) -> None:
    wheel = built_wheel.path  # built offline by the environment's setuptools

    venv = tmp_path / "venv"
    # The system site-packages provide the dependencies (nothing is downloaded); the venv
    # gets only the wheel, and its copy shadows any sbamp_twin installed outside it.
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip",
                    str(venv)], check=True, timeout=60)
    python = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", "--no-index", str(wheel)],
                   check=True, env=clean_env(), capture_output=True, timeout=120)

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    own = elsewhere / "my_scenario.yaml"  # a user's own copy loads as well
    shutil.copy2(ROOT / "scenarios" / "straightaway.yaml", own)
    env = clean_env()
    where = subprocess.run(
        [str(python), "-c", "import sbamp_twin.sim.tracks as t, sbamp_twin.sim.world as w, "
         "sbamp_twin.sim.car_profile as c, sbamp_twin.builtin_scenarios as b, sbamp_twin; "
         "print(t.__file__); print(t.models_dir()); print(w.CAR_XML); print(c.CARS_DIR); "
         "print(b.scenarios_dir()); print(sbamp_twin.load_scenario('my_scenario.yaml').track)"],
        cwd=elsewhere, env=env, capture_output=True, text=True, check=True, timeout=60)
    module, models, car, cars, scenarios, own_track = where.stdout.split()
    site = venv / "lib"
    assert site in Path(module).parents and site in Path(models).parents, where.stdout
    assert Path(car).is_file() and Path(car).parent == Path(models)
    assert Path(cars).parent == Path(models) and (
        not (ROOT / "models" / "cars").is_dir() or any(Path(cars).glob("*.yaml")))  # profiles
    assert site in Path(scenarios).parents and own_track == "straightaway", where.stdout

    cli = venv / "bin" / "sbamp-twin"
    tracks = subprocess.run([str(cli), "tracks"], cwd=elsewhere, env=env, capture_output=True,
                            text=True, timeout=60)
    assert tracks.returncode == 0, tracks.stderr
    assert {"corridor_5x2", "indoor_loop", "straightaway"} <= set(tracks.stdout.split())
    listed = subprocess.run([str(cli), "scenarios"], cwd=elsewhere, env=env,
                            capture_output=True, text=True, timeout=60)
    assert listed.returncode == 0, listed.stderr
    names = {line.split()[0] for line in listed.stdout.splitlines()}
    assert names == {p.stem for p in (ROOT / "scenarios").glob("*.yaml")}
    # A built-in scenario by name, with no checkout in sight.
    run = subprocess.run([str(cli), "run", "straightaway", "--duration", "1.5", "--no-record",
                          "--out", "out"], cwd=elsewhere, env=env, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    metrics = json.loads((elsewhere / "out" / "metrics.json").read_text())
    assert metrics["track"] == "straightaway" and metrics["duration_s"] == pytest.approx(1.5)
    assert metrics["distance_m"] > 0.1
