"""Opening a run: the Foxglove layout shipped with the package and ``view --foxglove``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sbamp_twin.errors import UserInputError
from sbamp_twin.recording.mcap import TOPICS
from sbamp_twin.recording.viewer import foxglove_layout, packaged_foxglove_layout


def test_packaged_layout_shows_recorded_topics_in_a_3d_panel_and_plots() -> None:
    layout = json.loads(packaged_foxglove_layout().read_text())
    panels = layout["configById"]
    (three_d,) = [v for k, v in panels.items() if k.startswith("3D!")]
    shown = {t for t, cfg in three_d["topics"].items() if cfg.get("visible")}
    assert {"/scan", "/rrt_path", "/occupancy_grid"} <= shown <= set(TOPICS)
    assert three_d["followTf"] == "base_link"
    plotted = [p["value"].split(".")[0] for k, v in panels.items() if k.startswith("Plot!")
               for p in v["paths"]]
    assert plotted and set(plotted) <= set(TOPICS)
    text = json.dumps(layout["layout"])
    assert all(k in text for k in panels)  # every panel is placed


def test_view_foxglove_writes_the_layout_next_to_the_mcap(tmp_path: Path) -> None:
    (tmp_path / "run.mcap").write_bytes(b"")
    done = subprocess.run(
        [sys.executable, "-m", "sbamp_twin.cli", "view", str(tmp_path), "--foxglove"],
        capture_output=True, text=True, check=True,
    )
    out = done.stdout + done.stderr
    assert (tmp_path / "foxglove_layout.json").read_text() == (
        packaged_foxglove_layout().read_text())
    assert "foxglove_layout.json" in out and "run.mcap" in out


def test_foxglove_without_mcap_names_the_missing_file(tmp_path: Path) -> None:
    with pytest.raises(UserInputError, match=r"run\.mcap"):
        foxglove_layout(tmp_path)
