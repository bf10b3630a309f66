"""Every example in docs/environments.md runs as written (in a fresh interpreter)."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "environments.md"
BLOCK = re.compile(r"```(python|bash)\n(.*?)```", re.S)


def blocks(lang: str) -> list[str]:
    return [code for kind, code in BLOCK.findall(DOC.read_text()) if kind == lang]


def _env(tmp_path: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{tmp_path}",
            "SBAMP_TWIN_CACHE": str(tmp_path / "cache"), "MUJOCO_GL": "egl",
            "PYOPENGL_PLATFORM": "egl"}


PYTHON = [code for code in blocks("python") if not code.startswith("# my_policy.py")]


def test_the_doc_has_an_example_per_interface() -> None:
    text = "\n".join(blocks("python") + blocks("bash"))
    for needle in ("SbampTwin-v0", "f110-v0", "f1tenth-v0", "make_dm_env", "--policy"):
        assert needle in text


@pytest.mark.slow
@pytest.mark.parametrize("code", PYTHON, ids=[f"example{i}" for i in range(len(PYTHON))])
def test_python_example_runs(code: str, tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(tmp_path),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip()  # each example prints what it got


@pytest.mark.slow
def test_policy_arm_example_runs_run_sweep_and_report(tmp_path: Path) -> None:
    (policy,) = [code for code in blocks("python") if code.startswith("# my_policy.py")]
    (tmp_path / "my_policy.py").write_text(policy)
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    (commands,) = blocks("bash")
    for line in commands.strip().splitlines():
        args = shlex.split(line)
        assert args[0] == "sbamp-twin"
        res = subprocess.run([sys.executable, "-m", "sbamp_twin.cli", *args[1:]],
                             cwd=tmp_path, env=_env(tmp_path), capture_output=True, text=True,
                             timeout=600)
        assert res.returncode == 0, f"{line}\n{res.stderr[-3000:]}"
    assert (tmp_path / "runs/mine/metrics.json").is_file()
    report = (tmp_path / "runs/sweep/report.md").read_text()
    assert "| condition | policy | rrt_pure_pursuit | sbamp |" in report
