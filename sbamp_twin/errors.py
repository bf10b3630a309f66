"""Typed exceptions. Each carries a message a user can act on; the CLI prints it as one
line and exits with code 2 (user mistakes never produce a traceback)."""

from __future__ import annotations


class SbampError(Exception):
    """Base class of every error sbamp-twin raises on purpose."""


class UserInputError(SbampError):
    """Bad input from the user: a missing file, an unknown name, a malformed value."""


class ScenarioError(UserInputError):
    """A scenario file that does not validate; the message names the file and field."""


class TrackError(UserInputError):
    """An unknown track, or a track/map file that cannot be read."""


class MapImportError(UserInputError):
    """A ROS map_server map (yaml + image) that cannot be imported."""


class SimulationUnstableError(UserInputError):
    """The physics met NaN or huge values (MuJoCo resets the state): the run is void. A
    scenario's own numbers (a violent push, a car profile out of range) cause it."""


class HardwareUnavailableError(UserInputError):
    """ROS 2 (rclpy) is not importable: the user must source a ROS 2 installation."""


class RecordingError(SbampError):
    """A recording's writer failed (a full disk, a file that cannot be created, a killed
    writer process): not the user's input, not a bug; the CLI prints it as one line and
    exits with code 1, as it does for the file system's own errors."""


def yaml_problem(exc: Exception) -> str:
    """A YAML parser error as one line: what is wrong and where ("mapping values are not
    allowed here at line 2, column 12"); PyYAML's own text spans several lines."""
    problem = getattr(exc, "problem", None) or getattr(exc, "context", None)
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    text = str(problem) if problem else " ".join(str(exc).split())
    return f"{text}{where}"
