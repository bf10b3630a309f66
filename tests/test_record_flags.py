"""--record / --no-record on `run` override the scenario's record: section; the experiment
scenarios record when run alone; a sweep records only with --record."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tests.cli_run import run_cli
from tests.test_signals import assert_recordings_readable

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = sorted(p for p in (ROOT / "scenarios").glob("*.yaml")
                     if p.stem.startswith(("exp", "obstacle_avoidance")))


def test_the_experiment_scenarios_ask_for_both_recordings() -> None:
    assert len(EXPERIMENTS) >= 9
    for path in EXPERIMENTS:
        record = yaml.safe_load(path.read_text()).get("record", {})
        assert record.get("rerun", True) and record.get("mcap", True), path.name


@pytest.mark.slow
@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda p: p.stem)
def test_run_record_on_every_experiment_writes_both_recordings(tmp_path: Path,
                                                              path: Path) -> None:
    # Copy it and switch its recording off: --record must win over the file.
    doc = yaml.safe_load(path.read_text())
    doc["record"] = {"rerun": False, "mcap": False}
    scenario = tmp_path / path.name
    scenario.write_text(yaml.safe_dump(doc))
    out = tmp_path / "run"
    code, text = run_cli("run", str(scenario), "--record", "--duration", "3", "--out", str(out))
    assert code == 0, text
    assert_recordings_readable(out)


@pytest.mark.slow
def test_no_record_wins_over_the_file_and_removes_an_earlier_recording(tmp_path: Path) -> None:
    out = tmp_path / "run"
    exp = str(ROOT / "scenarios" / "exp2_combined.yaml")
    code, text = run_cli("run", exp, "--duration", "0.5", "--out", str(out))
    assert code == 0, text
    assert {"recording.rrd", "run.mcap"} <= {p.name for p in out.iterdir()}  # as the file says
    code, text = run_cli("run", exp, "--duration", "0.5", "--no-record", "--out", str(out))
    assert code == 0, text
    # The directory describes one run: the new one, which recorded nothing.
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "scene.json",
                                                      "trajectory.csv"]


@pytest.mark.slow
def test_a_sweep_records_only_with_record(tmp_path: Path) -> None:
    scen = tmp_path / "s.yaml"
    scen.write_text("name: s\ntrack: corridor_5x2\nduration_s: 0.3\n"
                    "record: {rerun: true, mcap: true}\nsweep: {trials: 1}\n")
    for flag, expect in (([], False), (["--record"], True)):
        out = tmp_path / f"sweep{len(flag)}"
        code, text = run_cli("sweep", str(scen), "--out", str(out), "--workers", "1",
                             "--arm", "sbamp", *flag)
        assert code == 0, text
        (trial,) = out.glob("default/sbamp/seed_*")
        names = {p.name for p in trial.iterdir()}
        assert ({"recording.rrd", "run.mcap"} <= names) is expect, names
