"""The scenario's ``hardware:`` section, loadable without ROS: defined in ``ros.config``
(shared by the stack's node and the car bridge)."""

from sbamp_twin.ros.config import BridgeConfig, HardwareConfig

__all__ = ["BridgeConfig", "HardwareConfig"]
