"""Built-in scenarios by name: `sbamp-twin run straightaway` from any directory."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sbamp_twin import load_scenario
from sbamp_twin.builtin_scenarios import list_scenarios, resolve_scenario, scenarios_dir
from sbamp_twin.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]


def test_the_built_ins_are_the_repository_scenarios() -> None:
    assert scenarios_dir() == ROOT / "scenarios"  # a source checkout / editable install
    assert list_scenarios() == sorted(p.stem for p in (ROOT / "scenarios").glob("*.yaml"))


@pytest.mark.parametrize("name", ["straightaway", "straightaway.yaml"])
def test_a_name_loads_the_built_in_from_anywhere(name: str, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert resolve_scenario(name) == ROOT / "scenarios" / "straightaway.yaml"
    sc = load_scenario(name)
    assert sc.name == "straightaway" and sc.source == str(ROOT / "scenarios" / "straightaway.yaml")


def test_an_existing_file_wins_over_a_built_in_name(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    text = (ROOT / "scenarios" / "straightaway.yaml").read_text()
    Path("straightaway.yaml").write_text(text.replace("name: straightaway", "name: mine"))
    assert resolve_scenario("straightaway.yaml") == Path("straightaway.yaml")
    assert load_scenario("straightaway.yaml").name == "mine"
    assert load_scenario("straightaway").name == "straightaway"  # no such file: the built-in


def test_a_path_with_a_directory_is_never_a_name(tmp_path: Path) -> None:
    missing = tmp_path / "straightaway.yaml"
    assert resolve_scenario(missing) == missing
    with pytest.raises(ScenarioError) as err:
        load_scenario(missing)
    assert str(err.value) == f"scenario file not found: {missing}"


def test_an_unknown_name_is_one_line_exit_2_pointing_at_the_list(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "sbamp_twin.cli", "run", "no_such_scenario"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "error: scenario file not found: no_such_scenario (nor a built-in scenario: "
        "`sbamp-twin scenarios` lists them)"]


def test_the_scenarios_command_lists_names_and_descriptions(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "sbamp_twin.cli", "scenarios"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    rows = dict(line.split(maxsplit=1) for line in proc.stdout.splitlines())
    assert sorted(rows) == list_scenarios()
    assert rows["straightaway"] == load_scenario("straightaway").description
