"""Racing speed in the real simulator (reduced size): both arms follow the speed profile.

- on a straight the mean speed is >= 0.9 of the nominal speed up to 5 m/s (no slowing for
  the end of a short plan);
- through the race circuit's hairpin and S-bend the car never exceeds the car profile's
  peak lateral acceleration by more than 10%.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.runtime.sim_runner import SimRun
from sbamp_twin.scenario import Scenario, load_scenario
from sbamp_twin.sim.car_profile import load_profile
from sbamp_twin.sim.world import WorldConfig

pytestmark = pytest.mark.slow
SCEN = Path(__file__).resolve().parents[1] / "scenarios"


def _run(track: str, arm: str, speed: float, duration: float) -> tuple[SimRun, dict]:
    sc = Scenario(name="racing_test", track=track, arm=arm, duration_s=duration,
                  nominal_speed=speed, safety={"max_speed": 8.0},
                  record={"rerun": False, "mcap": False})
    run = SimRun(sc)
    return run, run.run()


@pytest.mark.parametrize(("arm", "speed"), [("sbamp", 2.0), ("sbamp", 5.0),
                                            ("rrt_pure_pursuit", 5.0)])
def test_mean_speed_on_a_straight_is_at_least_90_percent_of_nominal(arm: str, speed: float):
    run, m = _run("straightaway", arm, speed, duration=6.0 + 20.0 / speed)
    tr = np.array(run.trajectory)
    section = (tr[:, 1] > 12.0) & (tr[:, 1] < 30.0)  # after the launch, before the end
    assert section.sum() > 10, "the car never reached the straight section"
    assert m["collisions"] == 0
    assert tr[section, 4].mean() >= 0.9 * speed


@pytest.mark.parametrize("arm", ["sbamp", "rrt_pure_pursuit"])
def test_cornering_stays_within_the_profiles_lateral_limit(arm: str):
    run, m = _run("race_circuit", arm, 5.0, duration=20.0)
    assert m["collisions"] == 0
    assert m["progress_m"] > 60.0  # through the hairpin (s ~ 40 m) and the S-bend
    tr = np.array(run.trajectory)
    # lateral acceleration v * yaw rate, from the true pose at odometry rate
    yaw_rate = np.gradient(np.unwrap(tr[:, 3]), tr[:, 0])
    a_lat = np.abs(tr[:, 4] * yaw_rate)
    peak = load_profile(WorldConfig().profile).peak_lateral_accel()
    assert a_lat.max() <= 1.1 * peak, (a_lat.max(), peak)


def test_race_scenarios_load():
    for path in sorted(SCEN.glob("race_*.yaml")):
        sc = load_scenario(path)
        assert sc.track == "race_circuit"
