"""Sweeps (local pool and Ray), Ctrl-C keeps finished trials, and reports."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sbamp_twin.report import mean_ci, write_report
from sbamp_twin.scenario import load_scenario
from sbamp_twin.sweep import plan_trials, run_sweep

ROOT = Path(__file__).resolve().parents[1]

TINY = """\
name: tiny
track: corridor_5x2
duration_s: {duration}
disturbances:
  - {{kind: teleport, at: 0.5, trigger: before_planning_cycle, dtheta: 0.5}}
record: {{rerun: false, mcap: false}}
sweep:
  trials: 2
  parameter: disturbances.0.dtheta
  values: [0.3, 0.6]
  label: rotation (rad)
"""


def tiny(tmp_path: Path, duration: float = 1.5) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.format(duration=duration))
    return path


def test_trials_cover_conditions_arms_and_seeds(tmp_path: Path) -> None:
    sc = load_scenario(tiny(tmp_path))
    trials = plan_trials(sc, tmp_path / "out")
    assert len(trials) == 2 * 2 * 2
    assert {t.condition for t in trials} == {"dtheta=0.3", "dtheta=0.6"}
    assert {t.arm for t in trials} == {"sbamp", "rrt_pure_pursuit"}
    assert {t.seed for t in trials} == {0, 1}
    assert len({t.out_dir for t in trials}) == len(trials)


def test_mean_ci_uses_student_t() -> None:
    mean, half, n = mean_ci([1.0, 2.0, 3.0])
    assert (mean, n) == (2.0, 3)
    assert half == pytest.approx(4.302653 * 1.0 / 3**0.5, rel=1e-5)


@pytest.mark.slow
def test_local_sweep_then_report(tmp_path: Path) -> None:
    sc = load_scenario(tiny(tmp_path))
    out = tmp_path / "sweep"
    summary = run_sweep(sc, out, workers=2)
    assert summary["completed"] == summary["planned"] == 8
    on_disk = json.loads((out / "summary.json").read_text())
    assert len(on_disk["trials"]) == 8
    for tr in on_disk["trials"]:
        m = json.loads((Path(tr["out_dir"]) / "metrics.json").read_text())
        assert m["seed"] == tr["seed"] and m["arm"] == tr["arm"]
        assert m["disturbances"][0]["magnitude"] == pytest.approx(tr["value"])
    report = write_report(out)
    text = report.read_text()
    assert "| dtheta=0.3 |" in text and "sbamp" in text and "±" in text
    assert (out / "rates.png").stat().st_size > 1000
    assert list(out.glob("trajectories_*.png"))
    # A second sweep finds every trial done and runs nothing.
    again = run_sweep(sc, out, workers=2)
    assert again["completed"] == 8


@pytest.mark.slow
def test_ray_executor_runs_trials(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    sc = load_scenario(tiny(tmp_path, duration=1.0)).with_overrides(
        sweep={"trials": 1, "arms": ["sbamp"]})
    summary = run_sweep(sc, tmp_path / "ray", workers=2, executor="ray")
    assert summary["completed"] == 1
    import ray

    ray.shutdown()


@pytest.mark.slow
def test_ctrl_c_stops_the_sweep_and_keeps_finished_trials(tmp_path: Path) -> None:
    path = tiny(tmp_path, duration=3.0)
    text = path.read_text().replace("trials: 2", "trials: 6")
    path.write_text(text)
    out = tmp_path / "sweep"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sbamp_twin.cli", "sweep", str(path), "--out", str(out),
         "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "COLUMNS": "120"})
    deadline = time.time() + 300  # a fresh clone compiles the numba kernels first
    while time.time() < deadline and len(list(out.glob("*/*/seed_*/metrics.json"))) < 2:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert 2 <= summary["completed"] < summary["planned"] == 24
    for tr in summary["trials"]:
        assert (Path(tr["out_dir"]) / "metrics.json").is_file()
