"""Perception and global planning: occupancy grid, next waypoint, anytime RRT*.

Pure numpy/scipy/numba; no MuJoCo or ROS import, so the simulator and the car share it.
The package root imports nothing, so loading ``planning.config`` (a scenario does) does
not compile the algorithms: import ``occupancy_grid``, ``next_waypoint``, ``rrt_star``.
"""
