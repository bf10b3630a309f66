"""The ROS 2 bridge: the same Stack on the physical car.

``node.StackNode`` is the node's logic behind a small ``RosInterface``;
``rclpy_adapter.RclpyInterface`` implements it with rclpy (imported lazily, only there);
``convert`` holds the message conversions. ``run_hardware(SCENARIO)`` is the entry point
of ``sbamp-twin run SCENARIO --hardware`` and ``python -m sbamp_twin.hardware SCENARIO``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def run_hardware(scenario: Path | str | Any) -> int:
    """Run a scenario (path or loaded ``Scenario``) on the car; see ``rclpy_adapter``."""
    # lazy: the ROS 2 adapter (rclpy) loads only for --hardware
    from sbamp_twin.hardware.rclpy_adapter import run_hardware as _run

    return _run(scenario)


__all__ = ["run_hardware"]
