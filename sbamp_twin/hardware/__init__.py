"""The stack on the car: ``sbamp-twin run SCENARIO --hardware``.

``node.StackNode`` is the node's logic behind a small ``RosInterface``;
``ros.rclpy_adapter.RclpyInterface`` implements it with rclpy (imported lazily, only
there); ``ros.convert`` holds the message conversions and ``ros.topics`` the topic table
shared with the car bridge (``bridge``). ``run_hardware(SCENARIO)`` is the entry point of
``sbamp-twin run SCENARIO --hardware`` and ``python -m sbamp_twin.hardware SCENARIO``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def run_hardware(
    scenario: Path | str | Any, out: Path | None = None, duration_s: float | None = None
) -> int:
    """Run a scenario (path or loaded ``Scenario``) on the car; see ``hardware.run``."""
    # lazy: the stack's node and the rclpy adapter load only for --hardware
    from sbamp_twin.hardware.run import run_hardware as _run

    return _run(scenario, out, duration_s)


__all__ = ["run_hardware"]
