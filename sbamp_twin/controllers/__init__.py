"""Controllers: the SBAMP controller and the RRT* + pure-pursuit baseline.

Neither imports MuJoCo nor ROS; they see only ``sbamp_twin.messages`` types. The package
root imports nothing, so loading ``controllers.config`` (a scenario does) compiles no
numba kernel: import ``sbamp``, ``pure_pursuit``, ``ackermann``, ``safety``, ``seds``.
"""
