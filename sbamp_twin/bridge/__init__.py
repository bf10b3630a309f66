"""The MuJoCo twin served as a ROS 2 car: ``sbamp-twin bridge SCENARIO``.

``node.CarNode`` is the car's side of the ROS graph (the mirror image of
``hardware.node.StackNode``, following the same ``ros.topics`` table); ``run.run_bridge``
steps the scenario's world, sensors and disturbances in sim time, paced to the wall clock,
and writes metrics.json, recording.rrd and run.mcap as ``run`` does.
"""

from __future__ import annotations
