"""Environments: the twin as a gymnasium env, an f1tenth_gym look-alike and a dm_env.

Importing this package registers the gymnasium ids (``SbampTwin-v0``, ``f110-v0``,
``f1tenth-v0``), so ``gymnasium.make("sbamp_twin.envs:SbampTwin-v0")`` works without
an import of ours; gymnasium itself is optional (``pip install 'sbamp-twin[envs]'``).
"""

from __future__ import annotations

from typing import Any

from sbamp_twin.envs.scenarios import DEFAULT, default_scenario, resolve_scenario

__all__ = ["DEFAULT", "F110Env", "SbampTwinEnv", "default_scenario", "make_dm_env",
           "register_envs", "resolve_scenario"]


def register_envs() -> None:
    """Register the gymnasium ids (idempotent; importing this package calls it)."""
    # lazy: gymnasium loads when an environment API is first used
    import gymnasium

    known = gymnasium.registry
    if "SbampTwin-v0" not in known:
        gymnasium.register(id="SbampTwin-v0", entry_point="sbamp_twin.envs.gym_env:SbampTwinEnv")
    # f1tenth_gym's two faces: gym 0.x (reset(poses), 4-tuple step) and v1.0 (gymnasium).
    # The gym 0.x API breaks gymnasium's checker and order wrappers, so they are off.
    if "f110-v0" not in known:
        gymnasium.register(id="f110-v0", entry_point="sbamp_twin.envs.f110:F110Env",
                           disable_env_checker=True, order_enforce=False)
    if "f1tenth-v0" not in known:
        gymnasium.register(id="f1tenth-v0", entry_point="sbamp_twin.envs.f110:F1TenthEnv")


def make_dm_env(scenario: Any = None, **kwargs: Any) -> Any:
    """The twin as a ``dm_control.rl.control.Environment`` (the default scenario if none)."""
    # lazy: dm_control loads only for the dm_env face
    from sbamp_twin.envs.dm_task import make_dm_env as make

    return make(scenario, **kwargs)


def __getattr__(name: str) -> Any:
    if name == "SbampTwinEnv":
        # lazy: the environments (MuJoCo) load on first use
        from sbamp_twin.envs.gym_env import SbampTwinEnv

        return SbampTwinEnv
    if name in ("F110Env", "F1TenthEnv"):
        # lazy: the environments (MuJoCo) load on first use
        from sbamp_twin.envs import f110

        return getattr(f110, name)
    raise AttributeError(f"module 'sbamp_twin.envs' has no attribute {name!r}")


try:
    register_envs()
except ImportError:  # gymnasium not installed: the dm_env face still works
    pass
