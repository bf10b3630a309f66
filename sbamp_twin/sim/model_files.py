"""Where the MJCF models, car profiles and tracks are: one lookup for every reader.

No MuJoCo here, so anything that needs a model file's path (car profiles, configs) can
import this without importing the simulator.
"""

from __future__ import annotations

import os
from pathlib import Path


def models_dir() -> Path:
    """The ``models`` directory: ``$SBAMP_TWIN_MODELS`` if set; else the one shipped inside
    the installed package (``sbamp_twin/models``, mapped from the repository's top-level
    ``models/`` at build time, see pyproject.toml); else, in a source checkout or an
    editable install, the repository's ``models/`` itself."""
    env = os.environ.get("SBAMP_TWIN_MODELS")
    if env:
        return Path(env).expanduser().resolve()
    package = Path(__file__).resolve().parents[1]
    shipped = package / "models"
    if shipped.is_dir():
        return shipped
    return package.parent / "models"


def tracks_dir() -> Path:
    return models_dir() / "tracks"


__all__ = ["models_dir", "tracks_dir"]
