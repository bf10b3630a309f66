"""Perception and global planning: occupancy grid, next waypoint, anytime RRT*.

Pure numpy/scipy/numba; no MuJoCo or ROS import, so the simulator and the car share it.
"""

from sbamp_twin.planning.collision_map import CollisionMap
from sbamp_twin.planning.next_waypoint import NextWaypointSelector, WaypointConfig
from sbamp_twin.planning.occupancy_grid import GridConfig, OccupancyGridMapper
from sbamp_twin.planning.rrt_star import RRTStar, RRTStarConfig

__all__ = [
    "CollisionMap",
    "GridConfig",
    "NextWaypointSelector",
    "OccupancyGridMapper",
    "RRTStar",
    "RRTStarConfig",
    "WaypointConfig",
]
