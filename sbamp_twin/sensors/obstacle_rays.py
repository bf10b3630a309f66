"""Exact rays against the run-time obstacles only, in a small shadow MuJoCo model.

``mj_multiRay`` visits every geom of the model for every ray, even geoms its group or
static filter eliminates (measured: ~0.5 ms for 812 rays over ~800 eliminated geoms), so
casting against the obstacles inside a world of thousands of wall boxes is still slow. The
shadow model holds only the obstacle slots (``sim.obstacles.add_obstacle_slots``, the same
slots in the same order); before each cast the slots' sizes, bounds, groups and mocap
poses are copied from the world, so its ``mj_multiRay`` is the exact cast the full model
would make against the obstacles.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from sbamp_twin.sim.obstacles import LIDAR_GROUP, add_obstacle_slots
from sbamp_twin.sim.world import World

_GROUPS = np.zeros(6, dtype=np.uint8)
_GROUPS[LIDAR_GROUP] = 1


class ObstacleRays:
    """Casts beams against the world's run-time obstacles (and nothing else)."""

    def __init__(self, world: World) -> None:
        self.world = world
        cfg = world.config
        spec = mujoco.MjSpec()
        add_obstacle_slots(spec, cfg.obstacle_slots, cfg.max_obstacle_half_extent,
                           cfg.obstacle_height)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        m = world.model
        names = [self.model.geom(g).name for g in range(self.model.ngeom)]
        self._src = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names],
                             dtype=np.int64)
        bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self.model.body(b).name)
                  for b in range(1, self.model.nbody)]
        if np.any(self._src < 0) or min(bodies, default=0) < 0:
            raise RuntimeError("the world's obstacle slots do not match its config")
        self._mocap = np.array([m.body_mocapid[b] for b in bodies], dtype=np.int64)
        self._own_mocap = self.model.body_mocapid[1:].astype(np.int64)

    def cast(self, origin: NDArray[np.float64], vec: NDArray[np.float64], nray: int,
             cutoff: float, geomid: NDArray[np.int32], dist: NDArray[np.float64]
             ) -> NDArray[np.float64]:
        """``mj_multiRay`` from ``origin`` along flat ``vec`` (3 nray) into ``dist``; -1 where
        no obstacle is hit within ``cutoff``. All -1 at no cost when no obstacle is in use."""
        if not self.world.obstacle_pool.geom_ids:
            dist[:nray] = -1.0
            return dist
        src, m, d, wm, wd = self._src, self.model, self.data, self.world.model, self.world.data
        m.geom_size[:] = wm.geom_size[src]
        m.geom_rbound[:] = wm.geom_rbound[src]
        m.geom_aabb[:] = wm.geom_aabb[src]
        m.geom_group[:] = wm.geom_group[src]
        d.mocap_pos[self._own_mocap] = wd.mocap_pos[self._mocap]
        d.mocap_quat[self._own_mocap] = wd.mocap_quat[self._mocap]
        mujoco.mj_kinematics(m, d)  # a few bodies: microseconds
        mujoco.mj_multiRay(m, d, origin, vec, _GROUPS, True, -1, geomid, dist, None, nray,
                           cutoff)
        return dist
