"""Opening a run: the Rerun viewer on ``recording.rrd``, and the Foxglove layout for ``run.mcap``.

Foxglove has no way to be told a layout from the command line, so ``foxglove_layout`` writes
the packaged layout next to the run's MCAP and says how to import it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from importlib import resources
from pathlib import Path

from sbamp_twin.errors import UserInputError
from sbamp_twin.recording.factory import MCAP_NAME, RRD_NAME

FOXGLOVE_LAYOUT_NAME = "foxglove_layout.json"


def _run_file(run_dir: Path, name: str, suffix: str, how: str) -> Path:
    run_dir = Path(run_dir)
    path = run_dir if run_dir.suffix == suffix else run_dir / name
    if not path.is_file():
        raise UserInputError(
            f"no {name} at {path}: run the scenario with recording on ({how}) "
            "or pass the run's output directory"
        )
    return path


def open_viewer(run_dir: Path) -> int:
    """Open the Rerun viewer on ``run_dir/recording.rrd`` (or on an .rrd path); returns the
    viewer's exit code."""
    rrd = _run_file(run_dir, RRD_NAME, ".rrd", "record: {rerun: true}")
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        # the native viewer would fail with a page of window-system errors
        raise UserInputError(
            f"no display to open the viewer on (DISPLAY and WAYLAND_DISPLAY are unset): run "
            f"`rerun {rrd} --web-viewer` and open the address it prints in a browser "
            "(forward its port over ssh), or copy the file to a machine with a display")
    exe = shutil.which("rerun")
    cmd = [exe, str(rrd)] if exe else [sys.executable, "-m", "rerun", str(rrd)]
    return subprocess.call(cmd)


def packaged_foxglove_layout() -> Path:
    """The Foxglove layout shipped with the package (3-D map, scan, path, grid; plots)."""
    return Path(str(resources.files("sbamp_twin.recording") / FOXGLOVE_LAYOUT_NAME))


def foxglove_layout(run_dir: Path) -> tuple[Path, Path]:
    """Copy the packaged Foxglove layout next to the run's MCAP; returns (mcap, layout)."""
    mcap = _run_file(run_dir, MCAP_NAME, ".mcap", "record: {mcap: true}")
    layout = mcap.parent / FOXGLOVE_LAYOUT_NAME
    shutil.copyfile(packaged_foxglove_layout(), layout)
    return mcap, layout


__all__ = ["FOXGLOVE_LAYOUT_NAME", "foxglove_layout", "open_viewer", "packaged_foxglove_layout"]
