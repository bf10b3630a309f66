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


class HardwareUnavailableError(UserInputError):
    """ROS 2 (rclpy) is not importable: the user must source a ROS 2 installation."""
