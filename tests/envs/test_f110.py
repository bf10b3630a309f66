"""f1tenth_gym compatibility: its constructor arguments, observation keys, step signatures,
and a planner written for it lapping the indoor loop."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import sbamp_twin.envs  # noqa: F401  (registers the ids)
from sbamp_twin.envs.f110 import KEYS, F110Error

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


@pytest.mark.slow
def test_an_f1tenth_gym_pure_pursuit_script_laps_the_indoor_loop(indoor_loop_map: Path,
                                                                  tmp_path: Path) -> None:
    # The script imports gymnasium and numpy only; its make line names our id. A fresh
    # interpreter proves nothing else of ours is needed.
    env = {**os.environ, "PYTHONPATH": str(ROOT), "SBAMP_TWIN_CACHE": str(tmp_path)}
    res = subprocess.run(
        [sys.executable, str(HERE / "f1tenth_pure_pursuit.py"),
         str(indoor_loop_map.with_suffix("")), str(indoor_loop_map.with_suffix(".csv")), "2.0"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    words = res.stdout.split()
    result = dict(zip(words[::2], words[1::2], strict=True))
    assert result["laps"] == "2" and result["collisions"] == "0", res.stdout
    assert float(result["lap_time"]) > 40.0  # 124 m at <= 2 m/s


def test_gym0_api_reset_with_poses_and_four_tuple_step(indoor_loop_map: Path) -> None:
    env = gymnasium.make("sbamp_twin.envs:f110-v0", map=str(indoor_loop_map.with_suffix("")),
                         map_ext=".pgm", num_agents=1, timestep=0.01)
    out = env.reset(np.array([[3.0, 1.0, 0.0]]))
    assert len(out) == 4
    obs, reward, done, _ = out
    assert set(KEYS) <= set(obs) and obs["ego_idx"] == 0
    assert obs["scans"].shape == (1, 812) and obs["poses_x"].shape == (1,)
    assert np.isfinite(obs["scans"]).all()  # f1tenth_gym reads max range, never inf
    assert (obs["poses_x"][0], obs["poses_y"][0]) == pytest.approx((3.0, 1.0), abs=1e-3)
    for _ in range(50):
        obs, reward, done, _info = env.step(np.array([[0.0, 1.0]]))
    assert reward == 0.01 and not done and obs["collisions"][0] == 0.0
    assert obs["linear_vels_x"][0] > 0.3 and obs["lap_counts"][0] == 0.0
    assert obs["lap_times"][0] == pytest.approx(0.5)
    assert env.observation_space.contains(obs)
    assert env.unwrapped.twin.sim.world.profile.name == "f1tenth_gym"  # its car, by default


def test_v1_gymnasium_api_with_config_and_options_poses(indoor_loop_map: Path) -> None:
    env = gymnasium.make("sbamp_twin.envs:f1tenth-v0", disable_env_checker=True, config={
        "map": str(indoor_loop_map), "num_agents": 1, "timestep": 0.02,
        "observation_config": {"type": "original"}, "lidar": {"num_beams": 1080, "fov": 4.7}})
    obs, _ = env.reset(seed=1, options={"poses": np.array([[3.0, 1.0, 0.0]])})
    assert obs["scans"].shape == (1, 1080)
    obs, reward, terminated, truncated, _info = env.step(np.array([[0.0, 1.0]]))
    assert reward == 0.02 and not terminated and not truncated


def test_a_collision_ends_the_episode_as_in_f1tenth_gym(indoor_loop_map: Path) -> None:
    env = gymnasium.make("sbamp_twin.envs:f110-v0", map=str(indoor_loop_map), num_agents=1,
                         safety=False)
    # Facing the outer wall (y = 0) 0.8 m away, full steer into it.
    obs, *_ = env.reset(np.array([[5.0, 0.8, -np.pi / 2]]))
    done, steps = False, 0
    while not done and steps < 300:
        obs, _, done, info = env.step(np.array([[0.0, 2.0]]))
        steps += 1
    assert done and obs["collisions"][0] == 1.0
    assert info["metrics"]["collisions"] == 1


@pytest.mark.parametrize(("kwargs", "says"), [
    ({"num_agents": 2}, "num_agents=2"),
    ({"map": "vegas"}, "bundled maps are not shipped"),
    ({"map": "/nonexistent/levine"}, "no map yaml at /nonexistent/levine.yaml"),
    ({"timestep": 0.5}, "timestep=0.5"),
])
def test_unsupported_f1tenth_arguments_say_which(kwargs: dict, says: str) -> None:
    args = {"map": "indoor_loop", **kwargs}
    with pytest.raises(F110Error, match=says):
        gymnasium.make("sbamp_twin.envs:f110-v0", **args)


def test_a_map_without_a_centerline_asks_for_one(indoor_loop_map: Path, tmp_path: Path) -> None:
    bare = tmp_path / "bare.yaml"
    bare.write_text(indoor_loop_map.read_text().replace(
        "image: indoor_loop.pgm", f"image: {indoor_loop_map.with_suffix('.pgm')}"))
    with pytest.raises(F110Error, match="no centerline CSV next to it"):
        gymnasium.make("sbamp_twin.envs:f110-v0", map=str(bare.with_suffix("")))
