"""f1tenth_gym's faces over the twin, so planners written for it run here unchanged.

``F110Env`` is the gym 0.x ``f110_gym:f110-v0`` API: ``make(..., map=PATH_WITHOUT_YAML,
map_ext=".png", num_agents=1, timestep=0.01)``, ``obs, reward, done, info =
env.reset(np.array([[x, y, theta]]))`` and ``env.step(np.array([[steer, speed]]))``.
``F1TenthEnv`` is the v1.0 gymnasium rewrite ``f1tenth_gym:f1tenth-v0``: ``make(...,
config={"map": ..., "num_agents": 1, "timestep": 0.01, "observation_config": {"type":
"original"}})``, ``obs, info = env.reset(seed=..., options={"poses": poses})`` and the
5-tuple ``step``. Both return f1tenth_gym's "original" observation keys: ``ego_idx``,
``scans``, ``poses_x``, ``poses_y``, ``poses_theta``, ``linear_vels_x``,
``linear_vels_y``, ``ang_vels_z``, ``collisions``, ``lap_times``, ``lap_counts`` (one
row per agent), with f1tenth_gym's episode end: a collision or two laps.

The car runs the ``f1tenth_gym`` car profile (f1tenth_gym's default params: linear
tyres, its mass and inertia, a_max) on the MuJoCo car unless the scenario or
``world={"profile": ...}`` names another. What differs, on purpose: ``params`` is not
read (a warning says so), the lidar is the SICK TIM781's 812 beams over 270 deg (pass
``lidar={"num_beams": 1080, "fov": 4.7}`` for f1tenth_gym's layout), physics runs at
1 kHz whatever ``timestep`` is (it sets the control period), and commands pass the
safety layer (``safety=False``).
A map needs a centerline CSV (f1tenth_racetracks format) for progress and laps: one
next to the yaml (``NAME.csv`` or ``NAME_centerline.csv``) or ``centerline=PATH``.
Underneath it is ``SbampTwinEnv`` on a scenario, so ``scenario=`` drops an f1tenth_gym
planner into any of our disturbance scenarios.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sbamp_twin.envs.gym_env import SbampTwinEnv, action_limits, scan_layout
from sbamp_twin.envs.scenarios import DEFAULT, resolve_scenario
from sbamp_twin.errors import UserInputError
from sbamp_twin.scenario import Scenario, _validate
from sbamp_twin.sim.tracks import list_tracks

F1TENTH_MAPS = ("vegas", "berlin", "skirk", "levine", "Spielberg")
LAPS_TO_FINISH = 2  # f1tenth_gym's episode ends after two laps
F1TENTH_PROFILE = "f1tenth_gym"  # models/cars/f1tenth_gym.yaml: its default params
KEYS = ("scans", "poses_x", "poses_y", "poses_theta", "linear_vels_x", "linear_vels_y",
        "ang_vels_z", "collisions", "lap_times", "lap_counts")


class F110Error(UserInputError):
    """An f1tenth_gym argument the twin cannot honour; the message names it."""


def _map_yaml(map_arg: str | Path) -> Path | str:
    """f1tenth_gym's ``map``: a path without (or with) ``.yaml``, or one of our tracks."""
    text = str(map_arg)
    if text in list_tracks():
        return text
    if text in F1TENTH_MAPS:
        raise F110Error(f"map {text!r}: f1tenth_gym's bundled maps are not shipped; pass the "
                        "path of its .yaml (without the extension, as f1tenth_gym takes it), "
                        f"or one of our tracks: {', '.join(list_tracks())}")
    path = Path(text).expanduser()
    if path.suffix.lower() not in (".yaml", ".yml"):
        path = path.with_name(path.name + ".yaml")
    if not path.is_file():
        raise F110Error(f"map: no map yaml at {path}")
    return path


def _centerline_for(yaml_path: Path, centerline: str | Path | None) -> Path:
    if centerline is not None:
        return Path(centerline).expanduser()
    stem = yaml_path.stem
    names = [f"{stem}.csv", f"{stem}_centerline.csv"]
    if stem.endswith("_map"):  # f1tenth_racetracks: NAME_map.yaml + NAME_centerline.csv
        names.append(f"{stem[:-4]}_centerline.csv")
    for name in names:
        if (yaml_path.parent / name).is_file():
            return yaml_path.parent / name
    raise F110Error(f"map {yaml_path}: no centerline CSV next to it (looked for "
                    f"{', '.join(names)}); pass centerline=PATH (x_m, y_m, w_tr_right_m, "
                    "w_tr_left_m)")


def f110_scenario(map: str | Path | None, *, num_agents: int = 1, timestep: float = 0.01,
                  centerline: str | Path | None = None, scenario: Any = None,
                  **fields: Any) -> Scenario:
    """The scenario an f1tenth_gym constructor call describes."""
    if num_agents != 1:
        raise F110Error(f"num_agents={num_agents}: the twin simulates one car "
                        "(docs/environments.md says what multi-agent would take)")
    if not 0.002 <= timestep <= 0.1:
        raise F110Error(f"timestep={timestep}: must be in [0.002, 0.1] s (it is the control "
                        "period; physics runs at 1 kHz)")
    base = resolve_scenario(scenario) if scenario is not None else _validate(
        {**DEFAULT, "name": "f110", "duration_s": 3600.0}, "<f110 environment>")
    data = base.replaced_data()  # the fields as stated (shared values once)
    if map is not None:
        track = _map_yaml(map)
        data["track"] = str(track)
        data["centerline"] = (str(_centerline_for(track, centerline))
                              if isinstance(track, Path) else centerline)
        data["start"], data["start_s"] = None, None
    rates = dict(data["rates"], control_hz=1.0 / timestep)
    if "profile" not in base.world.model_fields_set:  # f1tenth_gym's car unless named
        data["world"] = {**data["world"], "profile": F1TENTH_PROFILE}
    data.update(rates=rates, **fields)
    return _validate(data, base.source or "<f110 environment>")


class _F110Core:
    """The f1tenth_gym observation, lap counting and episode end over ``SbampTwinEnv``."""

    def __init__(self, map: str | Path | None, map_ext: str, num_agents: int,
                 timestep: float, ego_idx: int, params: dict[str, Any] | None,
                 centerline: str | Path | None, scenario: Any, safety: bool,
                 render_mode: str | None, fields: dict[str, Any]) -> None:
        if params:
            warnings.warn("f1tenth_gym 'params' are not used: the car runs the twin's "
                          f"'{F1TENTH_PROFILE}' car profile (f1tenth_gym's default params); "
                          "pass world={'profile': NAME_OR_YAML} for another", stacklevel=3)
        del map_ext  # the map yaml's own `image` names the image file
        self.timestep = float(timestep)
        self.ego_idx = int(ego_idx)
        sc = f110_scenario(map, num_agents=num_agents, timestep=timestep,
                           centerline=centerline, scenario=scenario, **fields)
        self.env = SbampTwinEnv(sc, safety=safety, render_mode=render_mode,
                                terminate_on_collision=True)
        self.num_agents = 1
        self.current_time = 0.0
        self.lap_times = np.zeros(1)
        self.lap_counts = np.zeros(1)
        self.render_callbacks: list[Any] = []

    def observation_space(self) -> spaces.Dict:
        n, range_max = scan_layout(self.env.scenario)
        big = 1e30

        def row(low: float = -big, high: float = big) -> spaces.Box:
            return spaces.Box(low, high, shape=(1,), dtype=np.float64)

        return spaces.Dict({
            "ego_idx": spaces.Discrete(1),
            "scans": spaces.Box(0.0, range_max, shape=(1, n), dtype=np.float64),
            **{k: row() for k in KEYS[1:7]},
            "collisions": row(0.0, 1.0),
            "lap_times": row(0.0),
            "lap_counts": row(0.0),
        })

    def action_space(self) -> spaces.Box:
        low, high = action_limits(self.env.scenario)
        return spaces.Box(low.reshape(1, 2).astype(np.float32),
                          high.reshape(1, 2).astype(np.float32), dtype=np.float32)

    def reset(self, poses: Any, seed: int | None) -> tuple[dict[str, Any], dict[str, Any]]:
        options = None
        if poses is not None:
            p = np.asarray(poses, dtype=np.float64)
            if p.shape != (1, 3):
                raise F110Error(f"poses: expected shape (1, 3) [[x, y, theta]], got {p.shape}")
            options = {"start": p[0]}
        obs, info = self.env.reset(seed=seed, options=options)
        self.current_time = 0.0
        self.lap_times[:] = 0.0
        self.lap_counts[:] = 0.0
        return self._observation(obs, info), info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape not in ((1, 2), (2,)):
            raise F110Error(f"action: expected shape (1, 2) [[steer, speed]], got {a.shape}")
        obs, _, terminated, truncated, info = self.env.step(a.reshape(2))
        self.current_time += self.timestep
        out = self._observation(obs, info)
        finished = self.lap_counts[0] >= LAPS_TO_FINISH
        done = bool(out["collisions"][0] or finished or terminated)
        if finished and not (terminated or truncated):
            info = self.env.end_episode()  # two laps: the run's metrics go in info
        info["checkpoint_done"] = np.array([bool(finished)])
        return out, self.timestep, done, bool(truncated and not done), info

    def _observation(self, obs: dict[str, Any], info: dict[str, Any]) -> dict[str, Any]:
        laps = float(obs["progress"][1])
        self.lap_counts[0] = laps
        if laps < LAPS_TO_FINISH:
            self.lap_times[0] = self.current_time
        pose, twist = obs["pose"], obs["twist"]
        return {
            "ego_idx": self.ego_idx,
            "scans": obs["scan"].astype(np.float64).reshape(1, -1),
            "poses_x": pose[0:1].copy(),
            "poses_y": pose[1:2].copy(),
            "poses_theta": pose[2:3].copy(),
            "linear_vels_x": twist[0:1].copy(),
            "linear_vels_y": twist[1:2].copy(),
            "ang_vels_z": twist[2:3].copy(),
            "collisions": np.array([1.0 if info["collisions"] > 0 else 0.0]),
            "lap_times": self.lap_times.copy(),
            "lap_counts": self.lap_counts.copy(),
        }


class F110Env(gym.Env):
    """f1tenth_gym 0.x (``f110_gym:f110-v0``): ``reset(poses)`` and a 4-tuple ``step``."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}  # noqa: RUF012 (gymnasium)

    def __init__(self, map: str | Path | None = None, map_ext: str = ".png",
                 num_agents: int = 1, timestep: float = 0.01, seed: int = 12345,
                 ego_idx: int = 0, params: dict[str, Any] | None = None,
                 integrator: Any = None, lidar_dist: float = 0.0,
                 centerline: str | Path | None = None, scenario: Any = None,
                 safety: bool = True, render_mode: str | None = None,
                 **scenario_fields: Any) -> None:
        del integrator, lidar_dist  # MuJoCo integrates; the lidar sits where the car has it
        self._core = _F110Core(map, map_ext, num_agents, timestep, ego_idx, params,
                               centerline, scenario, safety, render_mode, scenario_fields)
        self.seed_value = int(seed)
        self.num_agents = 1
        self.ego_idx = int(ego_idx)
        self.timestep = float(timestep)
        self.render_mode = render_mode
        self.observation_space = self._core.observation_space()
        self.action_space = self._core.action_space()
        self.metadata = {**self.metadata, "render_fps": round(1.0 / timestep)}

    @property
    def twin(self) -> SbampTwinEnv:
        """The underlying ``SbampTwinEnv`` (its ``sim`` holds the run)."""
        return self._core.env

    def reset(  # type: ignore[override]  # f1tenth_gym 0.x: reset(poses) -> 4-tuple
            self, poses: Any = None, **kwargs: Any) -> tuple[dict[str, Any], float, bool,
                                                             dict[str, Any]]:
        obs, info = self._core.reset(poses, kwargs.get("seed", self.seed_value))
        return obs, 0.0, False, info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, dict[str, Any]]:  # type: ignore[override]
        obs, reward, done, truncated, info = self._core.step(action)
        return obs, reward, done or truncated, info

    def add_render_callback(self, callback_func: Any) -> None:
        """Accepted for f1tenth_gym scripts; the twin has no pyglet window to draw in."""
        self._core.render_callbacks.append(callback_func)

    def render(self, mode: str = "human") -> np.ndarray | None:  # type: ignore[override]
        """A frame with ``render_mode="rgb_array"``; f1tenth_gym's window modes do nothing
        here (no display: record the run or use ``sbamp-twin view`` instead)."""
        return self._core.env.render() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self._core.env.close()


class F1TenthEnv(gym.Env):
    """f1tenth_gym v1.0 (``f1tenth_gym:f1tenth-v0``): ``config=`` dict, gymnasium API."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}  # noqa: RUF012 (gymnasium)

    def __init__(self, config: dict[str, Any] | None = None, render_mode: str | None = None,
                 **kwargs: Any) -> None:
        cfg = {"map": None, "num_agents": 1, "timestep": 0.01, "ego_idx": 0,
               "observation_config": {"type": None}, **(config or {}), **kwargs}
        obs_type = (cfg.get("observation_config") or {}).get("type")
        if obs_type not in (None, "original"):
            raise F110Error(f"observation_config.type={obs_type!r}: only 'original' is "
                            "provided (f1tenth_gym's keys scans, poses_x, ...)")
        if cfg.get("control_input", ["speed", "steering_angle"]) != ["speed", "steering_angle"]:
            raise F110Error("control_input: only ['speed', 'steering_angle'] (the action is "
                            "[[steer, speed]] per agent)")
        fields = {k: v for k, v in cfg.items() if k in ("lidar", "duration_s", "disturbances",
                                                        "campaign", "nominal_speed")}
        self._core = _F110Core(cfg["map"], ".png", cfg["num_agents"], cfg["timestep"],
                               cfg["ego_idx"], cfg.get("params"), cfg.get("centerline"),
                               cfg.get("scenario"), cfg.get("safety", True), render_mode,
                               fields)
        self.seed_value = int(cfg.get("seed", 12345))
        self.num_agents = 1
        self.timestep = float(cfg["timestep"])
        self.render_mode = render_mode
        self.observation_space = self._core.observation_space()
        self.action_space = self._core.action_space()
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.timestep)}

    @property
    def twin(self) -> SbampTwinEnv:
        return self._core.env

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        poses = (options or {}).get("poses")
        return self._core.reset(poses, self.seed_value if seed is None else seed)

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        return self._core.step(action)

    def add_render_callback(self, callback_func: Any) -> None:
        self._core.render_callbacks.append(callback_func)

    def render(self) -> np.ndarray | None:
        return self._core.env.render() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self._core.env.close()
