"""The dm_env face through dm_control: dm_env's own conformance tests and the specs
checked against real observations."""

from __future__ import annotations

import numpy as np
import pytest
from absl.testing import absltest
from dm_control.rl import control
from dm_env import StepType, test_utils

from sbamp_twin.envs import make_dm_env


class DmEnvConformanceTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """dm_env's test_utils: reset/step contract, specs, and an episode that ends."""

    def make_object_under_test(self) -> control.Environment:
        return make_dm_env(duration_s=0.25)

    def make_action_sequence(self):
        # 0.25 s at 60 Hz is 15 steps: 40 cross an episode end and the auto-reset.
        for k in range(40):
            yield np.array([0.2 * np.sin(k / 5.0), 1.0])


def test_default_scenario_specs_match_real_observations() -> None:
    env = make_dm_env()  # the default scenario: the indoor loop
    assert isinstance(env, control.Environment)
    assert env.physics.env.scenario.track == "indoor_loop"
    spec, action = env.observation_spec(), env.action_spec()
    assert action.shape == (2,) and action.minimum[0] == -action.maximum[0]
    ts = env.reset()
    assert ts.step_type == StepType.FIRST
    for _ in range(5):
        for key, s in spec.items():
            s.validate(ts.observation[key])  # shape, dtype and bounds of every entry
        assert set(ts.observation) == set(spec)
        ts = env.step(np.array([0.0, 1.0]))
    assert ts.step_type == StepType.MID and ts.discount == 1.0
    assert env.control_timestep() == 1.0 / 60.0
    assert env.physics.time() == pytest.approx(0.083)  # control ticks lie on the 1 ms grid


def test_time_limit_ends_with_discount_one_and_metrics_and_episodes_are_seeded() -> None:
    env = make_dm_env(duration_s=0.2)
    scans = []
    for _ in range(2):
        ts = env.reset()
        scans.append(ts.observation["scan"].copy())
        while not ts.last():
            ts = env.step(np.array([0.0, 1.0]))
        assert ts.discount == 1.0  # a time limit, not a terminal state
        assert env.physics.info["metrics"]["duration_s"] == 0.2
    assert env.physics._seed == 1  # episode k runs with seed scenario.seed + k
    assert not np.array_equal(scans[0], scans[1])  # different lidar noise
    frame = env.physics.render(height=48, width=64)
    assert frame.shape == (48, 64, 3)


if __name__ == "__main__":
    absltest.main()
