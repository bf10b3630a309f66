"""`sbamp-twin view` on a machine without a display says what to do instead."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sbamp_twin.errors import UserInputError
from sbamp_twin.recording import viewer


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="X11/Wayland variables")
def test_no_display_is_one_line_naming_the_web_viewer(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "recording.rrd").write_bytes(b"")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    launched: list[object] = []
    monkeypatch.setattr(subprocess, "call", lambda *a, **k: launched.append(a) or 0)
    with pytest.raises(UserInputError) as err:
        viewer.open_viewer(tmp_path)
    assert "--web-viewer" in str(err.value) and "recording.rrd" in str(err.value)
    assert "\n" not in str(err.value) and not launched
    monkeypatch.setenv("DISPLAY", ":0")  # with a display the viewer is launched
    assert viewer.open_viewer(tmp_path) == 0 and len(launched) == 1
