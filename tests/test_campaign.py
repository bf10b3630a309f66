"""The safety campaign, reduced: both campaign scenarios through the sweep and the report,
on seeds the test picks itself (not the ones the docs report), SBAMP arm.

The full campaign (1,000 disturbances per arm) is in docs/safety.md. Here each track runs
one seed with 8 disturbances (pose teleports and faults): no collision, at most one
disturbance not recovered, and the report lists every failure with a re-run command.

The seeds are fixed so that CI sees the same runs every time: indoor_loop 259367 is one
that fresh seeds found stranding the car after a pose jump, office_floor 209739 the seed
that stranded it on the indoor loop. ``SBAMP_CAMPAIGN_SEEDS=fresh`` draws two new ones
(printed in the test id, for a re-run); ``SBAMP_CAMPAIGN_SEEDS=1,2`` names them.
"""

from __future__ import annotations

import json
import os
import random
from pathlib import Path

import pytest

from sbamp_twin.failure_report import failures, rerun_command
from sbamp_twin.report import write_report
from sbamp_twin.scenario import load_scenario
from sbamp_twin.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]


def _seeds() -> list[int]:
    chosen = os.environ.get("SBAMP_CAMPAIGN_SEEDS", "")
    if chosen == "fresh":  # the campaign in the docs used 0..24
        return random.SystemRandom().sample(range(1000, 1_000_000), 2)
    if chosen:
        return [int(s) for s in chosen.split(",")]
    return [259367, 209739]


SEEDS = _seeds()


@pytest.mark.slow
@pytest.mark.parametrize(("track", "seed"), zip(("indoor_loop", "office_floor"), SEEDS,
                                                strict=True))
def test_reduced_campaign_has_no_collision_and_recovers(tmp_path: Path, track: str,
                                                        seed: int) -> None:
    sc = load_scenario(ROOT / "scenarios" / f"campaign_{track}.yaml")
    # 8 disturbances, the last one at most 6 + 7 x 9 s in, and its 8 s to recover.
    sc = sc.with_path_value("disturbances.0.count", 8).with_overrides(seed=seed,
                                                                      duration_s=78.0)
    summary = run_sweep(sc, tmp_path, trials=1, workers=1, arms=("sbamp",))
    (trial,) = summary["trials"]
    m = trial["metrics"]
    rows = failures(summary)
    where = f"track {track}, seed {seed}: {[(r['kind'], r['t'], r['failure']) for r in rows]}"
    assert len(m["disturbances"]) == 8, where
    assert m["collisions"] == 0, where
    assert len(rows) <= 1, where
    kinds = {d["kind"] for d in m["disturbances"]}
    assert kinds - {"translation", "rotation"}, "the campaign injected no fault"
    report = write_report(tmp_path).read_text()
    assert f"## Failures ({len(rows)})" in report
    for r in rows:
        assert rerun_command(summary, r) in report


def test_the_report_lists_every_failure_with_seed_time_kind_and_rerun(tmp_path: Path) -> None:
    def trial(arm: str, seed: int, dists: list[dict]) -> dict:
        return {"condition": "default", "value": None, "arm": arm, "seed": seed,
                "out_dir": str(tmp_path / arm / str(seed)),
                "metrics": {"duration_s": 186.0, "disturbances": dists, "collisions": 0}}

    ok = {"kind": "translation", "t": 6.0, "magnitude": 0.4, "recovered": True,
          "failure": None, "time_to_recover_s": 1.0}
    blind = {"kind": "lidar_blackout", "t": 21.5, "magnitude": 1.2, "recovered": False,
             "failure": "timeout", "time_to_recover_s": None,
             "fault": {"blind": True, "time_to_stop_command_s": 0.11,
                       "time_to_standstill_s": 0.4, "distance_blind_m": 0.25,
                       "collisions_during": 0}}
    crash = {**ok, "kind": "rotation", "t": 180.0, "recovered": False, "failure": "collision"}
    summary = {"scenario": "campaign_x", "source": "scenarios/campaign_x.yaml",
               "parameter": None, "label": None, "planned": 2, "completed": 2,
               "trials": [trial("sbamp", 3, [ok, blind]), trial("rrt_pure_pursuit", 7, [crash])]}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    text = write_report(tmp_path).read_text()
    assert "## Failures (2)" in text
    assert ("`sbamp-twin run scenarios/campaign_x.yaml --arm sbamp --seed 3 --duration 32 "
            "--out runs/rerun_sbamp_seed3_t22`") in text
    assert "--arm rrt_pure_pursuit --seed 7 --duration 186" in text  # capped at the run
    assert "| sbamp | lidar_blackout | 1 | 0 (0.0%) | 0 | 0.110 | 0.400 | 0.250 |" in text
    assert "| rrt_pure_pursuit | rotation | 1 | 0 (0.0%) | 1 |" in text


@pytest.mark.slow
def test_a_pose_jump_beside_a_wall_does_not_strand_the_car() -> None:
    """The failure the full campaign found (office floor, SBAMP, seed 14): a 0.3 m pose
    jump at t = 34.5 s fused scans that left hits inside the car's footprint, beside the
    laser, where no beam clears them; the car stood still until a teleport moved it. The
    car's footprint is now known free in the grid (``clear_footprint``)."""
    from sbamp_twin.runtime.sim_runner import SimRun

    sc = load_scenario(ROOT / "scenarios" / "campaign_office_floor.yaml").with_overrides(
        seed=14, duration_s=44.0, arm="sbamp")
    m = SimRun(sc).run()
    jump = next(d for d in m["disturbances"] if d["kind"] == "pose_jump")
    assert jump["t"] == pytest.approx(34.48, abs=0.01)  # the same campaign draw
    assert jump["recovered"], jump
    assert m["collisions"] == 0
