"""Fixtures of the environment tests: the indoor loop as a ROS map (yaml + pgm + CSV)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from sbamp_twin.sim.tracks import load_track, rasterize


def write_track_as_map(track_name: str, out_dir: Path, resolution: float = 0.05) -> Path:
    """``out_dir/NAME.yaml`` + ``NAME.pgm`` (map_saver shades) + ``NAME.csv`` of a track:
    what an f1tenth_gym user has for a map."""
    track = load_track(track_name)
    grid = rasterize(track, resolution)
    img = np.where(grid.data > 50, 0, 254).astype(np.uint8)[::-1]  # row 0 = top in a PGM
    h, w = img.shape
    (out_dir / f"{track_name}.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + img.tobytes())
    ox, oy = grid.origin.x, grid.origin.y
    (out_dir / f"{track_name}.yaml").write_text(
        f"image: {track_name}.pgm\nresolution: {resolution}\norigin: [{ox}, {oy}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    shutil.copy(track.xml_path.with_suffix(".csv"), out_dir / f"{track_name}.csv")
    return out_dir / f"{track_name}.yaml"


@pytest.fixture(scope="session")
def indoor_loop_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_track_as_map("indoor_loop", tmp_path_factory.mktemp("maps"))


@pytest.fixture(autouse=True)
def _map_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Imported maps go to a temporary cache, not the user's ~/.cache."""
    monkeypatch.setenv("SBAMP_TWIN_CACHE", str(tmp_path_factory.getbasetemp() / "map_cache"))
