"""The numba kernels of a run, compiled when the wheel is built instead of on the first run.

A first ``sbamp-twin run`` used to spend ~15 s (2 cores) compiling ~30 kernels that every
later run loads from numba's cache in milliseconds. Building a wheel (``pip install .``,
setup.py) now runs ``python -m sbamp_twin.kernel_cache`` on the built tree: it compiles the
kernels below for the one signature each call site passes, and the wheel ships the cache files
in the package's ``__pycache__`` folders. That works because numba stamps an index with a hash
of the source's content (not its mtime, which pip does not keep) and keys each entry by the
signature, the CPU, the bytecode and numba's version: a wheel built on the machine that runs it
(what ``pip install .`` and an sdist do) loads; another CPU, Python or numba version simply
misses and numba compiles as before, so a miss costs time, never a wrong result.

numba reads the package's ``__pycache__`` when it is writable and ``NUMBA_CACHE_DIR`` is unset.
Otherwise (a read-only site-packages, a user's ``NUMBA_CACHE_DIR``) it caches elsewhere, so the
locator hook registered here copies the shipped files into the directory numba picked when that
directory holds no valid index of the kernel. Every module with kernels imports this one before
its decorators. An editable install compiles into the source tree's own ``__pycache__`` (setup.py).

``ENTRY_POINTS`` lists only kernels called from Python (compiling one compiles the kernels it
calls). A signature is written as ``float64``/``int64``/``bool`` scalars and ``dtype[ndim]``
C-contiguous arrays, ``const dtype[ndim]`` read-only ones. When a call site's types change,
tests/test_kernel_cache.py names the kernel that compiled on a first run: update it here.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pickle
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numba
from numba import types
from numba.core import caching

ENTRY_POINTS: dict[str, str] = {
    "sbamp_twin.controllers.ackermann:_footprint_along_arc":
        "float64, float64, float64, float64, float64, int64, float64[1], float64[1]",
    "sbamp_twin.controllers.path_kernels:interp_one": "float64, float64[1], float64[1]",
    "sbamp_twin.controllers.path_kernels:nearest_on_path":
        "float64, float64, float64[2], float64[1]",
    "sbamp_twin.controllers.path_kernels:point_at_arc": "float64, float64[2], float64[1]",
    "sbamp_twin.controllers.safety:_min_ttc":
        "float64[1], float64[1], float64[1], float64[1], bool, float64, float64, float64, "
        "float64, float64, float64",
    "sbamp_twin.controllers.safety:_min_ttc_of_speeds":
        "float64[1], float64[1], float64[1], float64[1], bool, float64, float64, float64, "
        "float64, float64, bool, float64, bool, float64",
    "sbamp_twin.controllers.scan_check:scan_pass":
        "float32[1], float64, float64, float64, float64, bool[1], float64[1], float64[1], "
        "float64[1], float64",
    "sbamp_twin.controllers.seds:_velocity_many":
        "float64[2], float64, float64, float64[2], float64[2]",
    "sbamp_twin.controllers.seds:_velocity_one": "float64, float64, float64, float64, float64[2]",
    "sbamp_twin.planning.border_index:_clearance":
        "float64[2], float64[1], float64[1], int64[1], int64, int64, int64, const bool[2], "
        "float64, float64, float64, float64[1]",
    "sbamp_twin.planning.border_index:_clearance_min":
        "float64[2], int64[1], float64[1], float64[1], int64[1], int64, int64, int64, "
        "const bool[2], float64, float64, float64, float64[1]",
    "sbamp_twin.planning.border_index:_clearance_one":
        "float64, float64, float64[1], float64[1], int64[1], int64, int64, int64, const bool[2], "
        "float64, float64, float64",
    "sbamp_twin.planning.border_index:_bucket_border_cells":
        "const bool[2], const uint64[1], int64, int64, int64, float64, float64, float64",
    "sbamp_twin.planning.grid_kernels:clear_footprint":
        "float32[2], bool[2], uint8[2], int32[2], float64, float64, float64, float64, float64, "
        "float64, float64, float64, float64, float64, float64, int64[1], int64[1]",
    "sbamp_twin.planning.grid_kernels:recount":
        "float32[2], float64, uint8[2], int32[2], int64[1], int64[1]",
    "sbamp_twin.planning.grid_kernels:snapshot": "int32[2], bool[2], uint8[2], bool",
    "sbamp_twin.planning.grid_message:_run_starts": "float32[1], int64[1]",
    "sbamp_twin.planning.grid_message:_spread": "int64[1], int8[1], bool[1], int8[1]",
    "sbamp_twin.planning.polyline_kernels:distance_to_polyline": "float64, float64, float64[2]",
    "sbamp_twin.planning.polyline_kernels:locate_on":
        "float64, float64, float64[2], float64[2], float64[1], float64[1], float64[1], float64, "
        "bool, bool, float64, float64, float64, float64",
    "sbamp_twin.planning.polyline_kernels:project_near":
        "float64, float64, float64[2], float64[2], float64[1], float64[1], float64[1], int64, "
        "int64, bool",
    "sbamp_twin.planning.polyline_kernels:project_on":
        "float64, float64, float64[2], float64[2], float64[1], int64[1]",
    "sbamp_twin.planning.raycast:fuse_scan":
        "float32[1], bool[1], uint8[1], int32[2], uint8[1], int64, float64, float64, float64, "
        "float64, float64, float64, float32[1], float64, float64, float64, float64, float64, "
        "bool, float64, float64, float64, float64, float64, int64[1], int64[1]",
    "sbamp_twin.planning.raycast:segment_clear":
        "const uint8[2], float64, float64, float64, float64, float64, float64, float64",
    "sbamp_twin.planning.raycast:segments_clear":
        "const uint8[2], float64, float64, float64, float64[2], float64[2]",
    "sbamp_twin.planning.rrt_star:_grow":
        "float64[2], int64[1], float64[1], int64[1], int64[1], bool[1], int64, int64, "
        "float64[2], const uint8[2], float64, float64, float64, int64[1], float64[1], float64, "
        "float64, float64, float64, float64, float64, bool, int64, float64, int64[1], int64[1], "
        "float64[1], int64[1]",
    "sbamp_twin.planning.tree_kernels:bound_by_cost":
        "float64[2], int64[1], float64[1], int64[1], int64[1], bool[1], int64, int64, int64, "
        "float64, float64, float64, float64, float64, const uint8[2], float64, float64, float64, "
        "bool[1], bool[1], int64[1], int64[1]",
    "sbamp_twin.planning.tree_kernels:chain_to": "int64[1], int64, int64[1]",
    "sbamp_twin.planning.tree_kernels:goal_and_margin":
        "float64[2], int64[1], float64[1], int64[1], int64[1], bool[1], int64, int64, float64, "
        "float64, float64, float64, const uint8[2], float64, float64, float64, bool[1], bool[1], "
        "int64[1], int64[1]",
    "sbamp_twin.planning.tree_kernels:prune_and_reroot":
        "float64[2], int64[1], float64[1], int64[1], int64[1], bool[1], int64, int64, int64, "
        "bool, bool, float64, float64, float64, const uint8[2], float64, float64, float64, "
        "bool[1], bool[1], int64[1], int64[1], float64[1]",
    "sbamp_twin.planning.tree_kernels:shortcut_path":
        "float64[2], int64[1], float64[1], int64[1], int64[1], int64, const uint8[2], float64, "
        "float64, float64, int64[1], int64[1]",
    "sbamp_twin.planning.tree_kernels:tree_edges": "float64[2], int64[1], int64",
    "sbamp_twin.planning.tree_kernels:where_on_map":
        "const uint8[2], float64, float64, float64, float64, float64",
    "sbamp_twin.sensors.lidar:_ranges":
        "float64[1], float64[1], bool, float64, float64, float32[1]",
    "sbamp_twin.sensors.wall_field:_march":
        "uint8[2], float32[2], float64, float64, float64[1], float64[1], float64, float64, "
        "float64, float64, float64[1]",
    "sbamp_twin.sim.step_loop:run_steps":
        "int64, int64, int64, int64, float64[1], float64[1], float64[1], float64[2], "
        "float64[1], float64[1], int64[1], float64[1], int64[1], float64[1]",
    "sbamp_twin.sim.tyre_forces:tyre_step":
        "float64[1], float64[1], float64[1], float64[2], float64[1], float64[1], int64[1]",
}

_PACKAGE = Path(__file__).resolve().parent


def parse_signature(text: str) -> tuple[Any, ...]:
    """The argument types of one ``ENTRY_POINTS`` signature (what ``numba.typeof`` gives
    for the arguments a call site passes)."""
    out: list[Any] = []
    for raw in text.split(","):
        match = re.fullmatch(r"(const )?(\w+)(?:\[(\d)\])?", raw.strip())
        const, name, ndim = match.groups() if match else (None, "", None)
        scalar = types.boolean if name == "bool" else getattr(types, name, None)
        if not isinstance(scalar, types.Type) or (const and not ndim):
            raise ValueError(f"kernel signature {text!r}: cannot read {raw.strip()!r}")
        out.append(types.Array(scalar, int(ndim), "C", readonly=bool(const)) if ndim else scalar)
    return tuple(out)


def kernel(name: str) -> Any:
    """The numba dispatcher named ``module:function`` in ``ENTRY_POINTS``."""
    module, _, function = name.partition(":")
    return getattr(importlib.import_module(module), function)


# -- seeding the cache numba picked from the one the wheel ships ---------------------------

def _index_stamp(path: Path) -> Any:
    """The source stamp an index file records, or None when it is missing, unreadable or
    from another numba (numba's format: a pickled version, then (stamp, overloads))."""
    try:
        with path.open("rb") as f:
            if pickle.load(f) != numba.__version__:
                return None
            return pickle.loads(f.read())[0]
    except Exception:  # a missing or foreign file: numba would ignore it too
        return None


def _copy_atomic(src: Path, dst: Path) -> None:
    # a concurrent run (a sweep's workers) sees the old file or the whole new one
    fd, tmp = tempfile.mkstemp(dir=dst.parent, prefix=f".{dst.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(src.read_bytes())
        os.replace(tmp, dst)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def seed(py_func: Any, py_file: str, locator: Any) -> bool:
    """Copy the shipped cache of ``py_func`` into the directory ``locator`` (numba's choice)
    points at, unless that directory already holds a valid index; True if it copied."""
    shipped = Path(py_file).resolve().parent / "__pycache__"
    dest = Path(locator.get_cache_path())
    if _PACKAGE not in shipped.parents or not shipped.is_dir() or dest.resolve() == shipped:
        return False
    modname = Path(py_file).stem
    qualname = getattr(py_func, "__qualname__", py_func.__name__).replace("<", "").replace(">", "")
    base = (f"{modname}.{qualname}-{locator.get_disambiguator()}"
            f".py{sys.version_info[0]}{sys.version_info[1]}{getattr(sys, 'abiflags', '')}")
    index = shipped / f"{base}.nbi"
    stamp = locator.get_source_stamp()
    if _index_stamp(dest / index.name) == stamp or _index_stamp(index) != stamp:
        return False
    try:
        for data in shipped.iterdir():  # data before the index that names it
            if data.name.startswith(f"{base}.") and data.suffix == ".nbc":
                _copy_atomic(data, dest / data.name)
        _copy_atomic(index, dest / index.name)
    except OSError:
        return False  # numba compiles, as without a shipped cache
    return True


class ShippedCacheSeeder:
    """First in numba's list of cache locators: it lets the stock locators choose the
    directory (NUMBA_CACHE_DIR, the package's __pycache__, the user's cache), seeds that
    directory from the shipped cache, and returns the stock locator, so numba behaves as it
    always does. Only this package's files are seeded."""

    stock: tuple[Any, ...] = ()

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> Any:
        for stock in cls.stock:
            locator = stock.from_function(py_func, py_file)
            if locator is not None:
                try:
                    seed(py_func, py_file, locator)
                except Exception:  # never stand between numba and its cache
                    pass
                return locator
        return None


def _register() -> None:
    impl: Any = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    classes = getattr(impl, "_locator_classes", None)
    if classes is None:  # another numba layout: no seeding, numba caches as it always does
        return
    if not any(c is ShippedCacheSeeder or c.__name__ == "ShippedCacheSeeder" for c in classes):
        ShippedCacheSeeder.stock = tuple(classes)
        impl._locator_classes = [ShippedCacheSeeder, *classes]


_register()


# -- compiling at build time ---------------------------------------------------------------

def compile_all(root: Path | None = None) -> list[str]:
    """Compile every entry point for its signature into numba's cache; the cache folders
    written. ``root``: the tree the kernels must come from (the build tree of a wheel)."""
    folders: set[str] = set()
    for name, signature in ENTRY_POINTS.items():
        dispatcher = kernel(name)
        source = Path(dispatcher.py_func.__code__.co_filename).resolve()
        if root is not None and root.resolve() not in source.parents:
            raise RuntimeError(f"{name} imports from {source}, not from {root}")
        dispatcher.compile(parse_signature(signature))
        folders.add(str(dispatcher._cache.cache_path))
    return sorted(folders)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=None,
                    help="fail unless the kernels are imported from this tree")
    args = ap.parse_args()
    t0 = time.perf_counter()
    folders = compile_all(args.root)
    print(f"compiled {len(ENTRY_POINTS)} numba entry points in {time.perf_counter() - t0:.1f} s "
          f"into {', '.join(folders)}")


if __name__ == "__main__":
    main()
