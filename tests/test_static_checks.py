"""ruff and mypy run on every CI run (the README's test line) and must pass."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_ruff_passes() -> None:
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "."], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.slow
def test_mypy_passes_on_the_whole_package() -> None:
    """Every module of sbamp_twin, with pyproject.toml's [tool.mypy] (pydantic plugin).
    mypy's incremental cache (.mypy_cache, git-ignored) makes reruns take seconds; a clean
    clone checks from scratch (~25 s of CPU)."""
    proc = subprocess.run([sys.executable, "-m", "mypy", "sbamp_twin"], cwd=ROOT,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
    assert "no issues found" in proc.stdout and "source files" in proc.stdout, proc.stdout
