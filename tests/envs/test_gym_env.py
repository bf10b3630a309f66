"""The gymnasium face: the checker, determinism, rendering, episode ends and the safety switch."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sbamp_twin.envs  # noqa: F401  (registers the ids)
from sbamp_twin.envs.gym_env import SbampTwinEnv

SHORT = {"duration_s": 0.5}


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized")  # physical units
def test_gymnasium_env_checker_passes_with_rendering() -> None:
    env = gymnasium.make("SbampTwin-v0", render_mode="rgb_array", width=96, height=64, **SHORT)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_make_by_module_path_without_importing_the_package_first() -> None:
    env = gymnasium.make("sbamp_twin.envs:SbampTwin-v0", **SHORT)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert obs["scan"].shape == (812,) and obs["scan"].dtype == np.float32
    assert info["collisions"] == 0
    env.close()


def test_same_seed_same_observations_and_a_different_seed_differs() -> None:
    env = SbampTwinEnv(**SHORT)

    def rollout(seed: int) -> list[np.ndarray]:
        obs, _ = env.reset(seed=seed)
        out = [obs["scan"].copy()]
        for _ in range(10):
            obs, *_ = env.step(np.array([0.1, 1.0], dtype=np.float32))
            out.append(np.concatenate([obs["scan"], obs["pose"]]))
        return out

    a, b, c = rollout(5), rollout(5), rollout(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))  # lidar noise


def test_episode_truncates_at_duration_with_the_runs_metrics_in_info() -> None:
    env = SbampTwinEnv(**SHORT)
    env.reset(seed=0)
    steps, total = 0, 0.0
    while True:
        _obs, reward, terminated, truncated, info = env.step(np.array([0.0, 1.0]))
        steps += 1
        total += reward
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert steps == 30  # 0.5 s at 60 Hz
    metrics = info["metrics"]
    assert metrics["arm"] == "policy" and metrics["duration_s"] == pytest.approx(0.5)
    assert total == pytest.approx(metrics["progress_m"])  # reward: progress along the line
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0, 1.0]))


def test_rgb_array_frames_show_the_world() -> None:
    env = SbampTwinEnv(render_mode="rgb_array", width=80, height=60, **SHORT)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image: floor, walls and car differ
    env.close()


def _drive_into_the_wall(safety: bool) -> tuple[int, dict]:
    # The corridor's end wall is 4.5 m ahead: 1.5 m/s straight at it.
    env = SbampTwinEnv(track="corridor_5x2", duration_s=4.0, stop_at_end=False, safety=safety,
                       terminate_on_collision=True)
    env.reset(seed=0)
    while True:
        _, _, terminated, truncated, info = env.step(np.array([0.0, 1.5]))
        if terminated or truncated:
            return info["collisions"], info["metrics"]


def test_safety_layer_is_on_by_default_and_switchable() -> None:
    collisions, metrics = _drive_into_the_wall(safety=True)
    assert collisions == 0 and metrics["safety_interventions"]["episodes"]["aeb"] >= 1
    collisions, metrics = _drive_into_the_wall(safety=False)
    assert collisions == 1  # terminate_on_collision ended it at the wall
    assert metrics["collisions"] == 1 and metrics["duration_s"] < 4.0


def test_a_script_that_never_closes_its_env_exits_without_a_traceback(tmp_path) -> None:
    # the episode left open is closed by the garbage collector at interpreter exit, when
    # signal handlers can no longer be restored
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = tmp_path / "train.py"
    script.write_text(
        "import gymnasium\nimport sbamp_twin.envs\n"
        "env = gymnasium.make('sbamp_twin.envs:SbampTwin-v0')\nenv.reset(seed=0)\n"
        "for _ in range(3):\n    env.step(env.action_space.sample())\nprint('stepped')\n")
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root), "MUJOCO_GL": "egl"}
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          env=env, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip() == "stepped", proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
