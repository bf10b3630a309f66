"""The ROS 2 room: all ROS message code, and the one module that imports rclpy.

- ``convert``: sbamp-twin messages <-> ROS 2 messages, both ways, written once;
- ``msg_defs``: where type names resolve (rosbags typestore or rclpy modules), and the
  .msg text of ackermann_msgs and tf2_msgs;
- ``cdr``: vectorised CDR templates for the MCAP recorder;
- ``config``: the scenario's ``hardware:`` section (topics, frames, timing);
- ``topics``: the one topic table of the car and the stack (f1tenth_system's names);
- ``build_msgs``: builds ackermann_msgs and tf2_msgs once into cached wheels;
- ``rclpy_adapter``: the thin rclpy layer (imported lazily by the two nodes:
  ``hardware.node.StackNode``, the stack on the car, and ``bridge.node.CarNode``, the twin
  as a car).

Users: ``hardware/`` (the stack's node), ``bridge/`` (the car), ``recording/mcap.py`` (the
recorder) and ``runtime/replay.py`` (log replay). Nothing here but ``rclpy_adapter``
imports rclpy, and only inside functions.
"""
