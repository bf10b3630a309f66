"""MuJoCo's warnings as log records.

MuJoCo's default warning handler appends to ``MUJOCO_LOG.TXT`` in the working directory (a
file outside any ``--out``) and prints to stdout. Every module that builds or steps a
MuJoCo model installs this handler instead (unless the embedding program installed one of
its own), so ``st.World`` used on its own logs like the CLI does.
"""

from __future__ import annotations

import logging

import mujoco

log = logging.getLogger(__name__)


def _mujoco_warning(message: str) -> None:
    text = " ".join(message.split())
    # NaN / huge values: World.step turns them into an error naming the time and cause
    level = logging.DEBUG if "simulation is unstable" in text else logging.WARNING
    log.log(level, "MuJoCo: %s", text)


def install_warning_handler() -> None:
    """Route MuJoCo's warnings to logging (once; an embedding program's handler stays)."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_mujoco_warning)


__all__ = ["install_warning_handler"]
