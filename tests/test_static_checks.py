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


# The typed configuration tree and the public contract; the rest of the package is not
# mypy-clean yet (imported modules are checked silently).
TYPED = ["sbamp_twin/__init__.py", "sbamp_twin/config_model.py", "sbamp_twin/params.py",
         "sbamp_twin/scenario.py", "sbamp_twin/messages.py", "sbamp_twin/errors.py",
         "sbamp_twin/metrics_report.py", "sbamp_twin/runtime/config.py",
         *(f"sbamp_twin/{p}/config.py" for p in ("planning", "controllers", "sensors", "sim",
                                                 "hardware"))]


@pytest.mark.slow
def test_mypy_passes_on_the_config_tree_and_the_public_contract() -> None:
    proc = subprocess.run([sys.executable, "-m", "mypy", "--follow-imports=silent", *TYPED],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
