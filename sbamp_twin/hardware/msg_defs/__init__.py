"""ROS 2 message definitions that rosbags' built-in typestores do not ship.

ackermann_msgs is what the F1/10 car's ackermann_mux consumes on ``/drive``. The text
below is the public ``.msg`` definition (field names, types and order are what make the
CDR bytes match); it is kept as Python strings so it ships with the package without any
package-data configuration.
"""

from __future__ import annotations

ACKERMANN_DRIVE = """\
float32 steering_angle
float32 steering_angle_velocity
float32 speed
float32 acceleration
float32 jerk
"""

ACKERMANN_DRIVE_STAMPED = """\
std_msgs/Header header
AckermannDrive drive
"""

# Type name -> .msg text, in dependency order (a type after the types it uses).
EXTRA_MSG_DEFS: dict[str, str] = {
    "ackermann_msgs/msg/AckermannDrive": ACKERMANN_DRIVE,
    "ackermann_msgs/msg/AckermannDriveStamped": ACKERMANN_DRIVE_STAMPED,
}

__all__ = ["ACKERMANN_DRIVE", "ACKERMANN_DRIVE_STAMPED", "EXTRA_MSG_DEFS"]
