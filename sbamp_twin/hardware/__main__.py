"""``python -m sbamp_twin.hardware SCENARIO``: run a scenario's stack on the car (ROS 2).

Same as ``sbamp-twin run SCENARIO --hardware``. Needs ROS 2 (the ``ros`` extra, or a sourced
installation on the car); without it prints a single line saying how to get it and exits
with code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sbamp_twin.errors import UserInputError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sbamp_twin.hardware",
        description=(
            "Run the SBAMP stack of SCENARIO on the F1/10 car over ROS 2: subscribes the "
            "scan and odometry topics, publishes ackermann_msgs/AckermannDriveStamped on "
            "the drive topic (see the scenario's hardware: section and docs/hardware.md). "
            "Stop with Ctrl-C; a zero-speed command is sent on the way out."
        ),
    )
    parser.add_argument("scenario", type=Path, help="a scenario YAML file (see scenarios/)")
    args = parser.parse_args(argv)
    # lazy: the stack's node and the rclpy adapter load only when run
    from sbamp_twin.hardware.run import run_hardware

    try:
        return run_hardware(args.scenario)
    except UserInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
