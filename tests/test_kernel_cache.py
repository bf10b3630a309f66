"""The numba kernels ship compiled in the wheel (sbamp_twin/kernel_cache.py): a first run after
installing it compiles nothing, whether numba reads the package's own cache or a
NUMBA_CACHE_DIR it seeds from it."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numba
import pytest
from numba.core import caching

from sbamp_twin import kernel_cache
from tests.source_copy import BuiltWheel, clean_env, source_copy

ROOT = Path(__file__).resolve().parents[1]


def test_every_entry_point_is_a_cached_kernel_with_a_readable_signature() -> None:
    for name, signature in kernel_cache.ENTRY_POINTS.items():
        dispatcher = kernel_cache.kernel(name)
        assert isinstance(dispatcher, numba.core.registry.CPUDispatcher), name
        assert dispatcher._cache.cache_path, f"{name}: not cache=True"
        args = kernel_cache.parse_signature(signature)
        assert len(args) == dispatcher.py_func.__code__.co_argcount, name


def test_signatures_read_as_numba_types_the_call_sites_pass() -> None:
    import numpy as np

    grid = np.zeros((3, 4), dtype=np.uint8)
    grid.setflags(write=False)
    assert kernel_cache.parse_signature("const uint8[2], float64[1], int64, bool") == (
        numba.typeof(grid), numba.typeof(np.zeros(3)), numba.typeof(3), numba.typeof(True))
    for bad in ("float64[1", "const int64", "float64[:]", "f64"):
        with pytest.raises(ValueError, match="cannot read"):
            kernel_cache.parse_signature(bad)


def test_the_seeder_comes_first_among_numba_cache_locators() -> None:
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    classes = impl._locator_classes
    assert classes[0] is kernel_cache.ShippedCacheSeeder
    assert kernel_cache.ShippedCacheSeeder not in kernel_cache.ShippedCacheSeeder.stock


def _compiled(log: str) -> list[str]:
    """Kernels a run compiled (NUMBA_DEBUG_CACHE prints where it saves each one)."""
    return sorted(set(re.findall(r"index saved to .*/([\w.]+)-\d+\.py\d+\.nbi", log)))


@pytest.mark.slow
def test_a_first_run_after_installing_the_wheel_compiles_no_kernel(
        tmp_path: Path, built_wheel: BuiltWheel) -> None:
    assert "numba kernels not precompiled" not in built_wheel.log, built_wheel.log[-2000:]
    wheel = built_wheel.path
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip",
                    str(venv)], check=True, timeout=60)
    subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"),
                    "install", "-q", "--no-deps", "--no-index", str(wheel)],
                   check=True, env=clean_env(), capture_output=True, timeout=120)
    cli = str(venv / "bin" / "sbamp-twin")

    def first_run(scenario: str, arm: str, **env: str) -> str:
        run = subprocess.run(
            [cli, "run", scenario, "--arm", arm, "--duration", "1", "--no-record", "--out",
             str(tmp_path / "out")], cwd=tmp_path, env=clean_env(NUMBA_DEBUG_CACHE="1", **env),
            capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr[-2000:]
        return run.stdout + run.stderr

    # numba reads the package's own __pycache__ (a user's writable venv)
    for scenario, arm in (("straightaway", "sbamp"), ("straightaway", "rrt_pure_pursuit"),
                          ("campaign_office_floor", "sbamp")):
        log = first_run(scenario, arm)
        assert not _compiled(log), (
            f"{scenario}/{arm} compiled {_compiled(log)} on a first run: a call site passes "
            "other types than sbamp_twin/kernel_cache.py ENTRY_POINTS lists, or a kernel is "
            "missing there")
        assert "data loaded from" in log
    # a cache directory of the user's own (as when site-packages is read-only): seeded
    user_cache = tmp_path / "numba-cache"
    log = first_run("straightaway", "sbamp", NUMBA_CACHE_DIR=str(user_cache))
    assert not _compiled(log), f"compiled {_compiled(log)} with an empty NUMBA_CACHE_DIR"
    assert any(user_cache.rglob("rrt_star._grow-*.nbi")), "NUMBA_CACHE_DIR was not seeded"


@pytest.mark.slow
def test_a_first_run_after_an_editable_install_compiles_no_kernel(tmp_path: Path) -> None:
    """The README's install line (`pip install -e .`) compiles the kernels into the source
    tree at install, so its first run loads them."""
    src = source_copy(tmp_path / "src")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip",
                    str(venv)], check=True, timeout=60)
    install = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install",
         "-v", "--no-deps", "--no-build-isolation", "--no-index", "-e", str(src)],
        env=clean_env(), capture_output=True, text=True, timeout=600)
    assert install.returncode == 0, install.stderr[-2000:]
    assert "numba kernels not precompiled" not in install.stderr, install.stderr[-2000:]
    assert any((src / "sbamp_twin").rglob("rrt_star._grow-*.nbi")), "nothing compiled at install"
    run = subprocess.run(
        [str(venv / "bin" / "sbamp-twin"), "run", "straightaway", "--duration", "1",
         "--no-record", "--out", str(tmp_path / "out")], cwd=tmp_path,
        env=clean_env(NUMBA_DEBUG_CACHE="1"), capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    log = run.stdout + run.stderr
    assert not _compiled(log), f"the first run compiled {_compiled(log)}"
    assert "data loaded from" in log and str(src) in log  # from the source tree's cache
