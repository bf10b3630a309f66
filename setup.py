"""Build hook: a wheel ships the numba kernels of a run compiled (sbamp_twin/kernel_cache.py),
and an editable install compiles them into the source tree, so the first ``sbamp-twin run``
after ``pip install .`` or ``pip install -e .`` loads them instead of compiling them.
Everything else about the package is declared in pyproject.toml."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyWithKernels(build_py):
    def run(self) -> None:
        super().run()
        # A wheel's kernels go into the built tree; an editable install's into the source
        # tree's own __pycache__, which its runs read.
        editable = getattr(self, "editable_mode", False)
        root = (Path(__file__).parent if editable else Path(self.build_lib)).resolve()
        # numba must write into the built tree's __pycache__ (its in-tree locator), not a
        # NUMBA_CACHE_DIR of the person building; the kernels must import from that tree.
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep)
        env.setdefault("MUJOCO_GL", "egl")
        done = subprocess.run([sys.executable, "-m", "sbamp_twin.kernel_cache", "--root",
                               str(root)], env=env, cwd=root, capture_output=True, text=True)
        if done.returncode == 0:
            print(done.stdout.strip())
        else:  # still a working wheel: its first run compiles, as a source checkout's does
            tail = (done.stderr.strip().splitlines() or ["?"])[-1]
            print(f"warning: numba kernels not precompiled ({tail}); the first run will "
                  "compile them", file=sys.stderr)


setup(cmdclass={"build_py": BuildPyWithKernels})
