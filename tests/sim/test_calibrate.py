"""Calibration recovers a profile from a log the twin recorded with that profile."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sbamp_twin.sim.calibrate import NAMES
from sbamp_twin.sim.car_profile import load_profile

ROOT = Path(__file__).resolve().parents[2]


def _get(raw: dict, key: str) -> float:
    for part in key.split("."):
        raw = raw[part]
    return float(raw)  # type: ignore[arg-type]


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "egl"}
    return subprocess.run([sys.executable, "-m", "sbamp_twin.cli", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_calibrate_recovers_a_different_profile_from_the_twins_log(tmp_path: Path):
    truth = load_profile("forzaeth_nuc2").model_dump(mode="json")
    truth["name"] = "truth"
    truth["tyres"]["front"].update(B=5.8, D=0.58)  # +21%, -11% from the NUC2 start
    truth["tyres"]["rear"]["B"] = 16.0  # -20%
    truth["steering"]["time_constant"] = 0.10  # -37%
    truth["drivetrain"].update(max_accel=7.0, max_decel=8.0)  # -23%, -12%
    truth_path = tmp_path / "truth.yaml"
    truth_path.write_text(yaml.safe_dump(truth))
    log = tmp_path / "excitation.mcap"
    rec = _cli("calibrate", "--record-excitation", str(log), "--profile", str(truth_path))
    assert rec.returncode == 0, rec.stderr
    out = tmp_path / "car.yaml"
    fit = _cli("calibrate", str(log), "--out", str(out))  # starts from forzaeth_nuc2
    assert fit.returncode == 0, fit.stderr
    assert "RMS yaw_rate" in fit.stdout and "tyres.front.B" in fit.stdout
    fitted = yaml.safe_load(out.read_text())
    for key in NAMES:
        assert _get(fitted, key) == pytest.approx(_get(truth, key), rel=0.10), key
        assert "calibrate" in fitted["sources"][key]
    assert load_profile(out).name == "car"  # a profile scenarios can name


def test_calibrate_without_a_log_is_a_one_line_error():
    res = _cli("calibrate")
    assert res.returncode == 2 and "give a LOG" in res.stderr and "Traceback" not in res.stderr


def test_excitation_csv_lists_the_manoeuvre(tmp_path: Path):
    path = tmp_path / "exc.csv"
    assert _cli("calibrate", "--excitation-csv", str(path)).returncode == 0
    rows = path.read_text().splitlines()
    assert rows[0] == "t,speed,steering_angle" and len(rows) > 10
