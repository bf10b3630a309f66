"""What a pip install reads of this checkout, copied without any build or compiled cache:
the install tests build from the copy (an in-tree build would leave build/ and *.egg-info
in the checkout, and the checkout's __pycache__ would hide what an install compiles)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def source_copy(src: Path) -> Path:
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    for name in ("sbamp_twin", "models", "scenarios", "build_support"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md", "setup.py", "MANIFEST.in"):
        shutil.copy2(ROOT / name, src / name)
    return src


def clean_env(**extra: str) -> dict[str, str]:
    """The environment of a user's shell: no path into this checkout, no numba cache of
    ours, headless MuJoCo."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "SBAMP_TWIN_MODELS", "VIRTUAL_ENV", "NUMBA_CACHE_DIR")}
    env.update(MUJOCO_GL="egl", PYOPENGL_PLATFORM="egl", **extra)
    return env


@dataclass(frozen=True)
class BuiltWheel:
    path: Path
    log: str  # pip's verbose output of the build (what the build step printed)


def build_wheel(tmp: Path) -> BuiltWheel:
    """The wheel ``pip wheel`` builds from a source copy, offline, with the environment's
    setuptools (which compiles the numba kernels into it)."""
    src = source_copy(tmp / "src")
    dist = tmp / "dist"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
         "-v", "-w", str(dist), str(src)],
        env=clean_env(), capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = dist.glob("sbamp_twin-*.whl")
    return BuiltWheel(wheel, build.stderr)
