"""A campaign seed that once left the car standing for ever after a ``pose_jump`` fault.

indoor_loop, seed 209739: the pose jump (45.2 s, odometry 0.4 m off for 0.4 s) made the
occupancy grid mark cells under and beside the car, behind the laser, that no later scan
cleared. The car sat in its own inflated obstacles: every sight line failed (the new plans'
escape waypoints were dropped), the commanded arc and the mirrored reverse arc were blocked,
and the car stood still from 45.7 s to the end of the run (the pose jump and the next two
faults timed out). Footprint clearing (``OccupancyGridMapper.clear_footprint``), sight
lines that may lead away from what is too close and the Ackermann escape manoeuvre each
address one link of that chain.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from sbamp_twin.runtime.sim_runner import run_scenario
from sbamp_twin.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_indoor_loop_seed_209739_recovers_from_the_pose_jump() -> None:
    sc = load_scenario(ROOT / "scenarios" / "campaign_indoor_loop.yaml")
    # The campaign test's reduced size; 60 s cover the pose jump and its 8 s to recover.
    sc = sc.with_path_value("disturbances.0.count", 8).with_overrides(seed=209739,
                                                                      duration_s=60.0)
    m = run_scenario(sc, None, record=False).metrics
    rows = [(d["kind"], round(d["t"], 2), d["failure"]) for d in m["disturbances"]]
    assert m["collisions"] == 0, rows
    (jump,) = [d for d in m["disturbances"] if d["kind"] == "pose_jump"]
    assert jump["recovered"] and jump["time_to_recover_s"] < 8.0, rows
    assert all(d["recovered"] or d["failure"] == "run_ended" for d in m["disturbances"]), rows
