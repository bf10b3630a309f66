"""setuptools' build backend, plus what a wheel build needs to compile the numba kernels.

setup.py imports the kernels' modules to compile them into the wheel, so an isolated wheel
build needs the packages those modules import. They are added for wheels and for editable
installs (which compile into the source tree), taken from pyproject.toml's dependencies, so
the build compiles with the numba the install will run.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F403  (the rest of the PEP 517 interface)

# what sbamp_twin's kernel modules import, directly or through sbamp_twin/__init__.py
_KERNEL_IMPORTS = {"numba", "numpy", "scipy", "mujoco", "pydantic", "pyyaml"}


def _kernel_requirements() -> list[str]:
    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    return [req for req in project["project"]["dependencies"]
            if re.split(r"[\s<>=!~;\[]", req, maxsplit=1)[0].lower() in _KERNEL_IMPORTS]


def get_requires_for_build_wheel(config_settings: dict[str, Any] | None = None) -> list[str]:
    return [*_setuptools.get_requires_for_build_wheel(config_settings), *_kernel_requirements()]


def get_requires_for_build_editable(config_settings: dict[str, Any] | None = None
                                    ) -> list[str]:
    return [*_setuptools.get_requires_for_build_editable(config_settings),
            *_kernel_requirements()]
