"""What a pip install reads of this checkout, copied without any build or compiled cache:
the install tests build from the copy (an in-tree build would leave build/ and *.egg-info
in the checkout, and the checkout's __pycache__ would hide what an install compiles)."""

from __future__ import annotations

import shutil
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
