"""The command line: every command documents itself; usage errors exit 2 without a traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

COMMANDS = ["run", "sweep", "report", "view", "import-map", "replay", "tracks"]


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sbamp_twin.cli", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(command: str) -> None:
    proc = cli(command, "--help")
    assert proc.returncode == 0
    assert "Usage" in proc.stdout and len(proc.stdout) > 200


@pytest.mark.parametrize("args", [["run"], ["bogus"], ["run", "x.yaml", "--seed", "many"]])
def test_usage_errors_exit_2_without_traceback(args: list[str]) -> None:
    proc = cli(*args)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr + proc.stdout


def test_tracks_lists_the_built_in_tracks() -> None:
    proc = cli("tracks")
    assert proc.returncode == 0
    assert {"corridor_5x2", "straightaway", "indoor_loop"} <= set(proc.stdout.split())


def test_view_without_a_recording_is_a_user_error(tmp_path) -> None:
    proc = cli("view", str(tmp_path))
    assert proc.returncode == 2
    assert proc.stderr.startswith("error:") and "Traceback" not in proc.stderr
