"""Every shipped scenario runs in the real simulator (reduced size), both arms.

These are the end-to-end checks of the paper's experiments; they take seconds each and
run in CI (marked slow so they can be selected or skipped locally with -m).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.runtime.sim_runner import run_scenario
from sbamp_twin.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"

pytestmark = pytest.mark.slow

REDUCED = {
    # scenario: duration for the CI run
    "straightaway": 16.0,
    "exp1_lateral_teleport": 12.0,
    "exp1_authors_budget": 12.0,
    "exp2_large_translation": 10.0,
    "exp2_large_rotation": 14.0,
    "exp2_tight_corner": 12.0,
    "exp2_combined": 14.0,
    "obstacle_avoidance_a": 14.0,
    "obstacle_avoidance_b": 14.0,
}


@pytest.mark.parametrize("name", sorted(REDUCED))
@pytest.mark.parametrize("arm", ["sbamp", "rrt_pure_pursuit"])
def test_scenario_runs_and_writes_metrics(tmp_path: Path, name: str, arm: str) -> None:
    sc = load_scenario(SCEN / f"{name}.yaml").with_overrides(
        arm=arm, duration_s=REDUCED[name], record={"rerun": False, "mcap": False})
    res = run_scenario(sc, tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m == json.loads(json.dumps(res.metrics, sort_keys=True))
    for key in ("collisions", "min_clearance_m", "disturbances", "planner_solution_rate_hz",
                "valid_command_rate_hz", "planner_latency_p50_s", "planner_latency_p95_s",
                "tracking_error_rms_m", "max_command_jump", "progress_m", "duration_s",
                "distance_m", "sim_steps", "wall_time_s", "real_time_factor",
                "safety_interventions"):
        assert key in m, key
    assert m["planner_cycles"] > 0
    assert len(m["disturbances"]) == len(sc.disturbances)
    if arm == "sbamp" and not name.startswith("exp1"):
        assert m["collisions"] == 0, m
        assert m["progress_m"] > 1.0


@pytest.mark.parametrize("name", ["exp2_large_translation", "exp2_large_rotation",
                                  "exp2_tight_corner", "exp2_combined",
                                  "obstacle_avoidance_a", "obstacle_avoidance_b"])
@pytest.mark.parametrize("seed", [1, 2])
def test_sbamp_never_collides_and_recovers(tmp_path: Path, name: str, seed: int) -> None:
    sc = load_scenario(SCEN / f"{name}.yaml").with_overrides(
        seed=seed, record={"rerun": False, "mcap": False})
    m = run_scenario(sc, None).metrics
    assert m["collisions"] == 0, m
    assert all(d["recovered"] for d in m["disturbances"]), m["disturbances"]


@pytest.mark.parametrize("seed", [0, 7])
def test_exp3_sbamp_recovers_from_at_least_19_of_20(seed: int) -> None:
    sc = load_scenario(SCEN / "exp3_loop_disturbances.yaml").with_overrides(
        seed=seed, record={"rerun": False, "mcap": False})
    m = run_scenario(sc, None).metrics
    assert len(m["disturbances"]) == 20
    assert m["collisions"] == 0, m
    assert m["disturbances_recovered"] >= 19, m["disturbances"]


def test_exp3_reduced_runs_both_arms(tmp_path: Path) -> None:
    base = load_scenario(SCEN / "exp3_loop_disturbances.yaml")
    for arm in ("sbamp", "rrt_pure_pursuit"):
        sc = base.with_overrides(arm=arm, duration_s=30.0,
                                 campaign={**base.campaign.model_dump(), "count": 3},
                                 record={"rerun": False, "mcap": False})
        m = run_scenario(sc, tmp_path / arm).metrics
        assert len(m["disturbances"]) == 3


def test_same_seed_gives_identical_metrics(tmp_path: Path) -> None:
    sc = load_scenario(SCEN / "exp2_large_rotation.yaml").with_overrides(
        duration_s=5.0, record={"rerun": False, "mcap": False})
    a = run_scenario(sc, tmp_path / "a").metrics
    b = run_scenario(sc, tmp_path / "b").metrics
    from sbamp_twin.metrics import WALL_CLOCK_KEYS

    for k in WALL_CLOCK_KEYS:
        a.pop(k, None)
        b.pop(k, None)
    assert a == b
    assert (tmp_path / "a" / "trajectory.csv").read_text() == \
        (tmp_path / "b" / "trajectory.csv").read_text()


def test_every_disturbance_kind_applies_in_the_simulator(tmp_path: Path) -> None:
    text = """\
name: kinds
track: straightaway
start: {x: 1.0, y: 0.0, theta: 0.0}
duration_s: 3.0
record: {rerun: false, mcap: false}
disturbances:
  - {kind: push, at: 0.5, impulse: [0.0, 1.5]}
  - {kind: spawn_obstacle, at: 0.6, name: b, shape: cylinder, pose: {x: 6.0, y: 1.0}}
  - {kind: move_obstacle, at: 1.0, name: b, pose: {x: 6.0, y: -1.0}}
  - {kind: teleport, at: 1.5, frame: track, dx: 0.5, dy: -0.3}
  - {kind: remove_obstacle, at: 2.0, name: b}
"""
    path = tmp_path / "kinds.yaml"
    path.write_text(text)
    m = run_scenario(load_scenario(path), tmp_path / "out").metrics
    kinds = [d["kind"] for d in m["disturbances"]]
    assert kinds == ["push", "spawn_obstacle", "move_obstacle", "translation", "remove_obstacle"]
    assert m["disturbances"][0]["magnitude"] == pytest.approx(1.5)
    assert m["disturbances"][3]["magnitude"] == pytest.approx(np.hypot(0.5, 0.3), abs=0.02)
    scene = json.loads((tmp_path / "out" / "scene.json").read_text())
    assert scene["obstacles"] == []  # removed again before the end
    traj = np.loadtxt(tmp_path / "out" / "trajectory.csv", delimiter=",", skiprows=1)
    assert np.max(np.abs(traj[:, 2])) > 0.05  # the push moved the car sideways
