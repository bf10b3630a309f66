"""The twin as a ``dm_control.rl.control.Environment`` (the ``dm_env`` interface).

dm_control splits an environment into a Physics (the simulator, stepped ``n_sub_steps``
times per control step) and a Task (specs, observation, reward, termination). Here the
Physics wraps a whole run of the twin: one ``step()`` is one control period of the
scenario (60 Hz), during which the 1 kHz MuJoCo physics, the lidar, odometry and the
scheduled disturbances advance exactly as in ``sbamp-twin run`` (it drives the same
``SbampTwinEnv`` tick loop). ``physics.timestep()`` is therefore the control period and
the Environment runs with ``n_sub_steps=1``; ``physics.render()`` gives a chase-camera
frame of the MuJoCo world.

Episodes: a scenario's ``duration_s`` ends one with discount 1 (a time limit, not a
terminal state); the end of an open centerline, or a collision with
``terminate_on_collision``, ends it with discount 0. Episode k runs with seed
``scenario.seed + k`` unless the task is given a ``random`` seed or RandomState, from
which it draws seeds.
"""

from __future__ import annotations

import collections
import contextlib
from collections.abc import Iterator
from typing import Any

import numpy as np
from dm_control.rl import control
from dm_env import specs

from sbamp_twin.envs.gym_env import SbampTwinEnv, action_limits, scan_layout
from sbamp_twin.envs.scenarios import resolve_scenario


class TwinPhysics(control.Physics):
    """dm_control's Physics over one twin run (see the module doc)."""

    def __init__(self, env: SbampTwinEnv) -> None:
        self.env = env
        self.legacy_step = True
        self._action: Any = np.zeros(2)
        self._seed = env.scenario.seed
        self._started = False
        self.observation: dict[str, Any] | None = None
        self.reward = 0.0
        self.terminated = False
        self.truncated = False
        self.info: dict[str, Any] = {}

    # -- control.Physics ------------------------------------------------------------------
    def step(self, n_sub_steps: int = 1) -> None:
        for _ in range(n_sub_steps):
            if self.terminated or self.truncated:
                return
            self.observation, reward, self.terminated, self.truncated, self.info = (
                self.env.step(self._action))
            self.reward = float(reward)

    def time(self) -> float:
        return float(self.observation["time"][0]) if self.observation is not None else 0.0

    def timestep(self) -> float:
        return 1.0 / self.env.scenario.rates.control_hz

    def set_control(self, control: Any) -> None:
        self._action = np.asarray(control, dtype=np.float64)

    @contextlib.contextmanager
    def reset_context(self) -> Iterator[TwinPhysics]:
        self.reset()
        yield self
        self.after_reset()

    def reset(self) -> None:
        # The run restarts in after_reset (or in the task's start_episode), once the task
        # has chosen the episode's seed: building a run twice would waste ~0.5 s.
        self._started = False

    def after_reset(self) -> None:
        if not getattr(self, "_started", False):
            self.start_episode(self._seed)

    def check_divergence(self) -> None:
        pass

    # -- extras ---------------------------------------------------------------------------
    def start_episode(self, seed: int) -> None:
        """Restart the run with ``seed``."""
        self._seed = int(seed)
        self.observation, self.info = self.env.reset(seed=self._seed)
        self.reward, self.terminated, self.truncated = 0.0, False, False
        self._started = True

    def render(self, height: int = 240, width: int = 320) -> np.ndarray:
        # lazy: offscreen rendering (OpenGL) only when rendering
        from sbamp_twin.sim.offscreen import ChaseCamera

        assert self.env.sim is not None, "render() after reset()"
        camera = ChaseCamera(self.env.sim.world, width, height)
        try:
            return camera.render()
        finally:
            camera.close()


class TwinTask(control.Task):
    """Drive the scenario: action (steering_angle, speed); reward = centerline progress."""

    def __init__(self, env: SbampTwinEnv, random: int | np.random.RandomState | None = None):
        self._env = env
        self._random = (np.random.RandomState(random) if isinstance(random, int | np.integer)
                        else random)
        self._episodes = 0
        low, high = action_limits(env.scenario)
        self._action_spec = specs.BoundedArray((2,), np.float64, low, high, name="steer_speed")
        num_beams, range_max = scan_layout(env.scenario)
        self._observation_spec = collections.OrderedDict(
            scan=specs.BoundedArray((num_beams,), np.float32, 0.0, range_max, name="scan"),
            pose=specs.Array((3,), np.float64, name="pose"),
            twist=specs.Array((3,), np.float64, name="twist"),
            collision=specs.BoundedArray((1,), np.float64, 0.0, 1.0, name="collision"),
            progress=specs.Array((2,), np.float64, name="progress"),
            time=specs.Array((1,), np.float64, name="time"),
        )

    # -- control.Task ---------------------------------------------------------------------
    def initialize_episode(self, physics: TwinPhysics) -> None:
        seed = (self._env.scenario.seed + self._episodes if self._random is None
                else int(self._random.randint(0, 2**31 - 1)))
        self._episodes += 1
        physics.start_episode(seed)

    def before_step(self, action: Any, physics: TwinPhysics) -> None:
        physics.set_control(action)

    def action_spec(self, physics: TwinPhysics) -> specs.BoundedArray:
        return self._action_spec

    def observation_spec(self, physics: TwinPhysics) -> collections.OrderedDict:
        return self._observation_spec

    def get_observation(self, physics: TwinPhysics) -> collections.OrderedDict:
        obs = physics.observation
        assert obs is not None
        return collections.OrderedDict(
            scan=obs["scan"],
            pose=obs["pose"],
            twist=obs["twist"],
            collision=np.array([float(obs["collision"])]),
            progress=obs["progress"],
            time=obs["time"],
        )

    def get_reward(self, physics: TwinPhysics) -> float:
        return physics.reward

    def get_termination(self, physics: TwinPhysics) -> float | None:
        if physics.terminated:
            return 0.0
        if physics.truncated:
            return 1.0
        return None


def make_dm_env(scenario: Any = None, *, random: int | np.random.RandomState | None = None,
                safety: bool = True, terminate_on_collision: bool = False,
                **overrides: Any) -> control.Environment:
    """A dm_env over ``scenario`` (a YAML path, a ``Scenario``, or None for the default);
    ``overrides`` replace top-level scenario fields. ``env.physics.info`` carries the
    run's metrics (``info["metrics"]``) after the last step."""
    env = SbampTwinEnv(resolve_scenario(scenario, overrides), safety=safety,
                       terminate_on_collision=terminate_on_collision)
    return control.Environment(TwinPhysics(env), TwinTask(env, random), n_sub_steps=1)
