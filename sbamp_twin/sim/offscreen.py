"""Offscreen RGB frames of a World with MuJoCo's renderer (``MUJOCO_GL=egl`` headless).

A chase camera follows the car: it looks at ``base_link`` from behind and above, turning
with the car's heading, so a frame shows the track ahead. ~80 ms per 640x480 frame on
these CPUs (software EGL), so render on demand, not every step.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import NDArray

from sbamp_twin.sim.world import World


class ChaseCamera:
    """Renders ``world`` from a camera ``distance`` m behind the car, ``elevation`` deg up."""

    def __init__(self, world: World, width: int = 640, height: int = 480, *,
                 distance: float = 3.0, elevation: float = -30.0) -> None:
        self.world = world
        # Clip planes are fractions of the model's extent, which the parked obstacle slots
        # blow up to kilometres: set them for a camera a few metres from the car.
        vis, extent = world.model.vis, max(float(world.model.stat.extent), 1e-6)
        vis.map.znear, vis.map.zfar = 0.02 / extent, 200.0 / extent
        self._renderer = mujoco.Renderer(world.model, height=height, width=width)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.distance = distance
        self._camera.elevation = elevation
        # Culled walls are not in the physics model: draw them from the wall model
        # (only its group 0, the walls; the floor is drawn already).
        self._walls_option = mujoco.MjvOption()
        self._walls_option.geomgroup[:] = 0
        self._walls_option.geomgroup[0] = 1
        self._perturb = mujoco.MjvPerturb()

    def render(self) -> NDArray[np.uint8]:
        """An (height, width, 3) uint8 frame of the world as it is now."""
        pose = self.world.pose()
        self._camera.lookat[:] = (pose.x, pose.y, 0.1)
        self._camera.azimuth = math.degrees(pose.theta)  # looking along the heading
        self._renderer.update_scene(self.world.data, camera=self._camera)
        if self.world.culls_walls:
            model, data = self.world.wall_scene
            mujoco.mjv_addGeoms(model, data, self._walls_option, self._perturb,
                                mujoco.mjtCatBit.mjCAT_STATIC, self._renderer.scene)
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()
