"""Session-wide test setup: deterministic property tests, and real ROS 2 nodes kept local.

Hypothesis runs derandomized by default, so the suite (and CI) sees the same examples on
every run; ``HYPOTHESIS_PROFILE=explore`` searches fresh random examples, many more of them.

DDS stays on this machine (loopback discovery) and each test session gets its own ROS
domain, so parallel test runs of other checkouts on the same machine never hear each
other. Both are set before anything initialises rclpy, and child processes inherit them.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, database=None)
settings.register_profile("explore", max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))


def pytest_configure(config: pytest.Config) -> None:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))


@pytest.fixture(scope="session")
def ros_messages() -> None:
    """rclpy plus ackermann_msgs and tf2_msgs: built once (~40 s), then from the cache."""
    from sbamp_twin.ros.build_msgs import ensure_ros_messages

    ensure_ros_messages()


@pytest.fixture(scope="session")
def built_wheel(tmp_path_factory: pytest.TempPathFactory):
    """One wheel of this checkout for the install tests (building it compiles every kernel:
    ~30 s on two cores, so the session builds it once)."""
    from tests.source_copy import build_wheel

    return build_wheel(tmp_path_factory.mktemp("wheel"))
