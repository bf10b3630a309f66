"""``SbampTwin-v0``: the twin as a gymnasium environment.

One episode is one run of a scenario with the ``policy`` arm: the same World, lidar,
odometry, disturbances, safety layer and metrics as ``sbamp-twin run`` (the runner's own
tick loop, paused at every control tick), with the agent's ``step(action)`` as the
policy. One step is one control period of the scenario (60 Hz by default); between
steps the 1 kHz physics, the 15 Hz lidar and the disturbances run as in ``run``.

- action: ``(steering_angle, speed)`` in rad and m/s (f1tenth_gym's order), through the
  safety layer (clamps, rate limits, watchdog, AEB; ``safety=False`` leaves only the
  car's actuator limits and servo ramps);
- observation: ``scan`` (812 beams), ``pose``, ``twist``, ``collision``, ``progress``,
  ``time`` (``sbamp_twin.runtime.policy_arm.make_observation``);
- reward: metres of progress along the centerline in the step, minus
  ``collision_penalty`` per collision;
- ``terminated`` at the end of an open centerline (or at a collision with
  ``terminate_on_collision``), ``truncated`` at the scenario's ``duration_s``;
  ``info["metrics"]`` at the end is the run's ``metrics.json`` content.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sbamp_twin.controllers.safety import SafetyLayer
from sbamp_twin.envs.scenarios import resolve_scenario
from sbamp_twin.runtime.policy_arm import Observation, PolicyStack
from sbamp_twin.runtime.sim_runner import SimRun
from sbamp_twin.scenario import Scenario

_BIG = 1e6  # finite bounds (gymnasium warns on infinite ones); no track is that large


def scan_layout(scenario: Scenario) -> tuple[int, float]:
    """(number of beams, range_max in m) of the scenario's lidar."""
    return scenario.lidar.num_beams, scenario.lidar.range_max


def observation_space(scenario: Scenario) -> spaces.Dict:
    num_beams, range_max = scan_layout(scenario)

    def box(n: int) -> spaces.Box:
        return spaces.Box(-_BIG, _BIG, shape=(n,), dtype=np.float64)

    return spaces.Dict({
        "scan": spaces.Box(0.0, range_max, shape=(num_beams,), dtype=np.float32),
        "pose": box(3),
        "twist": box(3),
        "collision": spaces.Discrete(2),
        "progress": box(2),
        "time": spaces.Box(0.0, _BIG, shape=(1,), dtype=np.float64),
    })


def action_limits(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(steering, speed) bounds: the safety layer's, i.e. the tighter of its and the car's."""
    cfg = scenario.stack_config()
    layer = SafetyLayer(cfg.safety, cfg.car)
    return (np.array([-layer.max_steer, layer.min_speed]),
            np.array([layer.max_steer, layer.max_speed]))


def action_space(scenario: Scenario) -> spaces.Box:
    low, high = action_limits(scenario)
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


class SbampTwinEnv(gym.Env[Observation, np.ndarray]):
    """The twin driven by an agent. ``scenario``: a YAML path, a ``Scenario``, or None for
    the default (``sbamp_twin.envs.scenarios.DEFAULT``); keyword ``overrides`` replace
    top-level scenario fields (``duration_s=5``, ``track="corridor_5x2"``, ...)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}  # noqa: RUF012 (gymnasium)

    def __init__(self, scenario: str | Path | Scenario | None = None, *,
                 render_mode: str | None = None, safety: bool = True,
                 terminate_on_collision: bool = False, collision_penalty: float = 1.0,
                 width: int = 640, height: int = 480, **overrides: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} "
                             f"or None, got {render_mode!r}")
        self.scenario = resolve_scenario(scenario, overrides).with_overrides(
            arm="policy", policy=None, record={"rerun": False, "mcap": False, "every_n": 1})
        self.render_mode = render_mode
        self.safety = safety
        self.terminate_on_collision = terminate_on_collision
        self.collision_penalty = float(collision_penalty)
        self._size = (width, height)
        self.observation_space: spaces.Dict = observation_space(self.scenario)
        self.action_space: spaces.Box = action_space(self.scenario)
        self.metadata = {**self.metadata, "render_fps": round(self.scenario.rates.control_hz)}
        self.sim: SimRun | None = None
        self._episode: Any = None
        self._camera: Any = None
        self._t = 0.0
        self._progress = 0.0
        self._collisions = 0
        self._done = True
        self._first_reset = True

    # -- gymnasium API --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Observation, dict[str, Any]]:
        """A new episode. ``seed`` None: the scenario's seed on the first reset, then seeds
        drawn from the environment's generator. ``options``: ``{"start": (x, y, theta)}``
        or any top-level scenario fields (e.g. ``{"duration_s": 3}``)."""
        super().reset(seed=seed)
        if seed is None:
            seed = (self.scenario.seed if self._first_reset
                    else int(self.np_random.integers(0, 2**31 - 1)))
        self._first_reset = False
        changes: dict[str, Any] = {"seed": seed, **(options or {})}
        if "start" in changes and not isinstance(changes["start"], dict):
            x, y, theta = (float(v) for v in np.asarray(changes["start"]).reshape(3))
            changes["start"] = {"x": x, "y": y, "theta": theta}
        self._close_episode()
        self.sim = SimRun(self.scenario.with_overrides(**changes))
        stack = self.sim.stack
        assert isinstance(stack, PolicyStack)
        stack.safety_enabled = self.safety
        self._stack = stack
        self._episode = self.sim.episode(external_actions=True)
        self._t = next(self._episode)  # the first control tick, sensors already read
        self._progress, self._collisions, self._done = 0.0, 0, False
        return self.sim.observe(self._t), self.info()

    def step(self, action: np.ndarray) -> tuple[Observation, SupportsFloat, bool, bool,
                                                  dict[str, Any]]:
        if self.sim is None or self._done:
            raise RuntimeError("call reset() before step() (the episode has ended)")
        sim = self.sim
        self._stack.set_action(action)
        ended = False
        try:
            self._t = self._episode.send(None)
        except StopIteration:
            ended = True
        collisions = sim.metrics.collisions
        new_collisions = collisions - self._collisions
        progress = sim.metrics.progress_m
        reward = (progress - self._progress) - self.collision_penalty * new_collisions
        self._progress, self._collisions = progress, collisions
        # A run ends early only at the end of an open centerline (the goal).
        terminated = ended and sim.result is not None and (
            sim.result["duration_s"] < self.sim.scenario.duration_s - 1e-9)
        if not ended and self.terminate_on_collision and new_collisions:
            terminated = True
            self.end_episode()
        truncated = ended and not terminated
        if ended:
            self._t = float(sim.result["duration_s"]) if sim.result else self._t
        self._done = terminated or truncated
        return sim.observe(self._t), float(reward), terminated, truncated, self.info()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() without render_mode: make the env with "
                            "render_mode='rgb_array'")
            return None
        if self.sim is None:
            raise RuntimeError("call reset() before render()")
        if self._camera is None:
            # lazy: offscreen rendering (OpenGL) only when rendering
            from sbamp_twin.sim.offscreen import ChaseCamera

            self._camera = ChaseCamera(self.sim.world, *self._size)
        return self._camera.render()

    def close(self) -> None:
        self._close_episode()
        super().close()

    # -- pieces ---------------------------------------------------------------------------
    def info(self) -> dict[str, Any]:
        """What ``reset`` and ``step`` return as ``info`` now (with ``metrics`` at the end)."""
        assert self.sim is not None
        info: dict[str, Any] = {"time": self._t, "collisions": self.sim.metrics.collisions,
                                "safety": self._stack.safety.last_intervention}
        if self.sim.result is not None:
            info["metrics"] = self.sim.result
        return info

    def end_episode(self) -> dict[str, Any]:
        """End the run now (e.g. a wrapper's own episode end); returns the final ``info``
        with the run's metrics. ``step`` then needs a ``reset``."""
        if self._episode is not None and self.sim is not None and self.sim.result is None:
            try:
                self._episode.send(True)
            except StopIteration:
                pass
        self._done = True
        return self.info()

    def _close_episode(self) -> None:
        if self._episode is not None:
            self._episode.close()  # closes the run's recorders
            self._episode = None
        if self._camera is not None:
            self._camera.close()
            self._camera = None
