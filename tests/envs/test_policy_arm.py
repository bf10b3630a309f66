"""The policy arm: an outside controller through run, sweep and report, and the gymnasium
env reproducing run's trajectory on the same seed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.envs.gym_env import SbampTwinEnv
from sbamp_twin.metrics import without_wall_clock
from sbamp_twin.report import write_report
from sbamp_twin.runtime.sim_runner import SimRun
from sbamp_twin.scenario import load_scenario
from sbamp_twin.sweep import run_sweep
from tests.envs.policies import gap_follower

ROOT = Path(__file__).resolve().parents[2]
POLICY = "tests.envs.policies:gap_follower"


@pytest.mark.slow
def test_gym_env_gives_the_same_trajectory_as_run_with_the_policy_arm() -> None:
    # The straightaway with its teleport (8 s, before a planning cycle) and lidar noise.
    sc = load_scenario(ROOT / "scenarios/straightaway.yaml").with_overrides(
        duration_s=9.0, seed=4, arm="policy", policy=POLICY)
    ran = SimRun(sc)
    run_metrics = ran.run()

    env = SbampTwinEnv(sc)
    obs, _ = env.reset(seed=4)
    while True:
        obs, _, terminated, truncated, info = env.step(gap_follower(obs))
        if terminated or truncated:
            break
    assert env.sim is not None
    # Tolerance: none. Both drive one tick loop with the same calls in the same order.
    assert env.sim.trajectory == ran.trajectory
    assert len(ran.trajectory) == 900
    env_metrics = dict(info["metrics"])
    assert env_metrics.pop("policy", None) is None  # the env has no named policy
    run_metrics = dict(run_metrics)
    assert run_metrics.pop("policy") == POLICY
    assert without_wall_clock(env_metrics) == without_wall_clock(run_metrics)
    assert run_metrics["disturbances"][0]["kind"] == "translation"


def _cli(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sbamp_twin.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_run_with_policy_writes_the_usual_outputs(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = _cli("run", "scenarios/straightaway.yaml", "--policy", POLICY, "--duration", "2",
               "--no-record", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "(policy, seed 0)" in res.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["arm"] == "policy" and metrics["policy"] == POLICY
    assert metrics["progress_m"] > 1.0 and metrics["collisions"] == 0
    assert (out / "trajectory.csv").is_file() and (out / "scene.json").is_file()


def test_policy_from_a_file_path_is_loaded(tmp_path: Path) -> None:
    from sbamp_twin.runtime.policy_arm import load_policy

    (tmp_path / "mine.py").write_text("def act(obs):\n    return 0.0, 0.5\n")
    assert load_policy(f"{tmp_path / 'mine.py'}:act")({}) == (0.0, 0.5)


@pytest.mark.parametrize(("spec", "says"), [
    ("no_such_module_xyz:f", "cannot import 'no_such_module_xyz'"),
    ("tests.envs.policies:missing", "has no callable 'missing'"),
    ("just_a_name", "expected 'module:function'"),
])
def test_bad_policy_is_one_line_exit_2(spec: str, says: str) -> None:
    res = _cli("run", "scenarios/straightaway.yaml", "--policy", spec, "--no-record")
    assert res.returncode == 2
    assert says in res.stderr and "--policy" in res.stderr and "Traceback" not in res.stderr


def test_an_action_that_is_not_steer_speed_is_a_clear_error() -> None:
    from sbamp_twin.runtime.policy_arm import PolicyError

    sc = load_scenario(ROOT / "scenarios/straightaway.yaml").with_overrides(
        duration_s=0.2, arm="policy", policy="tests.envs.policies:not_an_action")
    with pytest.raises(PolicyError, match=r"\(steering_angle, speed\)"):
        SimRun(sc).run()


def test_policy_arm_without_a_policy_is_a_scenario_error() -> None:
    from sbamp_twin.errors import ScenarioError

    sc = load_scenario(ROOT / "scenarios/straightaway.yaml").with_overrides(arm="policy")
    with pytest.raises(ScenarioError, match="field 'policy'"):
        SimRun(sc).run()


TINY = """\
name: tiny_policy
track: corridor_5x2
duration_s: 1.5
disturbances:
  - {kind: teleport, at: 0.5, trigger: before_planning_cycle, dtheta: 0.3}
record: {rerun: false, mcap: false}
policy: tests.envs.policies:straight_ahead
sweep:
  trials: 1
  arms: [sbamp, rrt_pure_pursuit, policy]
"""


@pytest.mark.slow
def test_policy_arm_appears_in_sweep_and_report_next_to_the_built_in_arms(
        tmp_path: Path) -> None:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    out = tmp_path / "sweep"
    summary = run_sweep(load_scenario(path), out, workers=1)
    assert {t["arm"] for t in summary["trials"]} == {"sbamp", "rrt_pure_pursuit", "policy"}
    policy_trial = next(t for t in summary["trials"] if t["arm"] == "policy")
    assert policy_trial["metrics"]["policy"] == "tests.envs.policies:straight_ahead"
    assert (out / "default" / "policy" / "seed_0" / "metrics.json").is_file()
    report = write_report(out).read_text()
    assert "| condition | policy | rrt_pure_pursuit | sbamp |" in report
    progress = report.split("### progress (m)")[1].splitlines()[4]
    assert progress.count("(n=1)") == 3  # a number in every arm's column


def test_sweep_policy_arm_without_a_policy_is_a_user_error(tmp_path: Path) -> None:
    from sbamp_twin.errors import UserInputError

    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.replace("policy: tests.envs.policies:straight_ahead\n", ""))
    with pytest.raises(UserInputError, match="arm 'policy' needs a controller"):
        run_sweep(load_scenario(path), tmp_path / "sweep", workers=1)


def test_cli_sweep_policy_adds_the_policy_arm(tmp_path: Path) -> None:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY.replace("policy: tests.envs.policies:straight_ahead\n", "")
                    .replace("arms: [sbamp, rrt_pure_pursuit, policy]", "arms: [sbamp]")
                    .replace("duration_s: 1.5", "duration_s: 0.3"))
    res = _cli("sweep", str(path), "--policy", "tests.envs.policies:straight_ahead",
               "--workers", "1", "--out", str(tmp_path / "sweep"))
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "sweep" / "summary.json").read_text())
    assert sorted(t["arm"] for t in summary["trials"]) == ["policy", "sbamp"]
    assert np.isfinite(summary["trials"][0]["metrics"]["progress_m"])
