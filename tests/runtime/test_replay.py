"""Replaying an MCAP that the simulator recorded reproduces that run's commands."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.errors import UserInputError
from sbamp_twin.runtime.replay import replay_log
from sbamp_twin.runtime.sim_runner import run_scenario
from sbamp_twin.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


def recorded_drive(mcap: Path) -> np.ndarray:
    from rosbags.highlevel import AnyReader

    from sbamp_twin.ros.convert import ros2_typestore

    rows = []
    with AnyReader([mcap], default_typestore=ros2_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == "/drive"]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            st = msg.header.stamp
            rows.append((st.sec + st.nanosec * 1e-9, msg.drive.speed, msg.drive.steering_angle))
    return np.asarray(rows)


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["sbamp", "rrt_pure_pursuit"])
def test_replay_of_a_sim_mcap_reproduces_its_commands(tmp_path: Path, arm: str) -> None:
    sc = load_scenario(ROOT / "scenarios" / "exp2_large_rotation.yaml").with_overrides(
        arm=arm, duration_s=4.0, record={"rerun": False, "mcap": True, "every_n": 1})
    run_scenario(sc, tmp_path / "run")
    mcap = tmp_path / "run" / "run.mcap"
    out = replay_log(mcap, sc, tmp_path / "replay")
    replayed = np.loadtxt(tmp_path / "replay" / "commands.csv", delimiter=",", skiprows=1,
                          ndmin=2)
    recorded = recorded_drive(mcap)
    assert out["commands"] == len(recorded) > 100
    np.testing.assert_allclose(replayed[:, 0], recorded[:, 0], atol=1e-6)
    # /drive carries float32 (ackermann_msgs): compare at float32 precision.
    np.testing.assert_allclose(replayed[:, 1], recorded[:, 1], atol=1e-5)
    np.testing.assert_allclose(replayed[:, 2], recorded[:, 2], atol=1e-5)
    assert np.abs(recorded[:, 1]).max() > 0.1  # the car really drove


def test_replay_rejects_missing_and_non_mcap_files(tmp_path: Path) -> None:
    sc = load_scenario(ROOT / "scenarios" / "exp2_large_rotation.yaml")
    with pytest.raises(UserInputError, match="not found"):
        replay_log(tmp_path / "none.mcap", sc, tmp_path / "o")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap")
    with pytest.raises(UserInputError, match="cannot read"):
        replay_log(junk, sc, tmp_path / "o")


def test_replay_cli_missing_log_is_one_line_exit_2(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "sbamp_twin.cli", "replay", str(tmp_path / "none.mcap"),
         "--scenario", str(ROOT / "scenarios" / "exp2_large_rotation.yaml"),
         "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1
