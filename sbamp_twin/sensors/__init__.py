"""Simulated sensors: a planar lidar and odometry, reading the MuJoCo world.

The package root imports nothing, so ``sensors.config`` loads without MuJoCo.
"""
