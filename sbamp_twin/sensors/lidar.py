"""A planar 2D lidar (SICK TIM781 defaults) cast in one ``mujoco.mj_multiRay`` call.

When the world culls its walls (``World.culls_walls``, big imported maps) the physics
model holds only the walls near the car: the static walls are then cast in
``World.wall_scene`` (every wall) and the obstacles in a shadow model, nearer hit per beam.

Beams leave the car's ``lidar`` site. Their directions are precomputed in the sensor
frame and rotated by the full site rotation each scan, so when the car pitches or rolls
the beams stay in the sensor plane, as on the real car. Only geom group 0 (walls and
run-time obstacles) is cast against: the car (groups 2, 3) and the floor (group 1) never
return.

Out-of-range readings follow REP 117, as documented in ``messages.Scan``: ``+inf`` when
nothing is hit within ``range_max``, ``-inf`` for a return closer than ``range_min``.
All beams of a sweep are cast at the same instant (``time_increment = 0``): the motion
distortion of a spinning mirror is not modelled.

Two casting modes (``LidarConfig.mode``). ``exact``: one ``mj_multiRay`` against group 0,
exact to float rounding; its cost grows with the number of geoms (~0.14 ms on a corridor,
~10 ms on an imported curved map of ~4,000 boxes). ``hybrid``: the static walls are
ray-marched on a distance field built once per world (``wall_field``: exact on imported
maps, whose boxes lie on the map's lattice, else within one cell), and ``mj_multiRay``
runs only against the run-time obstacles in a shadow model (``obstacle_rays``); each beam
takes the nearer hit. ``auto`` (default) picks ``hybrid`` when the track has more than
``hybrid_above_walls`` static wall geoms, or more than ``hybrid_lattice_above_walls`` that
all lie on the field's lattice (an imported map such as Levine hall's 33 boxes, where the
field is exact and ~3x faster than ``mj_multiRay``), so the project's small tracks keep the
exact cast, bit for bit. With no obstacle spawned the obstacle cast is skipped.
"""

from __future__ import annotations

import math
import weakref

import mujoco
import numba as nb
import numpy as np
from numpy.typing import NDArray

import sbamp_twin.kernel_cache  # noqa: F401  (before the kernels: a wheel ships them compiled)
from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import Scan
from sbamp_twin.sensors.config import LidarConfig
from sbamp_twin.sensors.obstacle_rays import ObstacleRays
from sbamp_twin.sensors.wall_field import (
    WallField,
    build_wall_field,
    footprints_digest,
    wall_footprints,
)
from sbamp_twin.sim.world import World

# Cast only against group 0 (walls + obstacles): never the floor (1) or the car (2, 3).
GEOMGROUP = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)

# One wall field per (world, resolution): built once, shared by every lidar on the world.
_FIELDS: weakref.WeakKeyDictionary[World, dict[float | None, WallField]] = (
    weakref.WeakKeyDictionary())
# And the last one built, by the walls it was built from: a sweep worker runs trial after
# trial on one map, each with a new World (on a 260 x 180 m map the field takes ~3 s).
_LAST_FIELD: dict[tuple[bytes, float | None], WallField] = {}


@nb.njit(cache=True, nogil=True)
def _ranges(dist: np.ndarray, noise: np.ndarray, noisy: bool, range_min: float,
            range_max: float, out: np.ndarray) -> None:
    """REP 117 ranges (float32) from hit distances (``-1``: no hit) plus range noise.

    A beam that hit is its distance (plus its noise draw), +inf beyond ``range_max`` and
    -inf below ``range_min``; a beam that hit nothing is +inf. The same IEEE operations as
    the numpy masks it replaced (an add, two compares, a cast), one pass instead of seven.
    """
    for i in range(dist.shape[0]):
        d = dist[i]
        if not d >= 0.0:
            out[i] = math.inf
            continue
        if noisy:
            d = d + noise[i]
        if d > range_max:
            out[i] = math.inf
        elif d < range_min:
            out[i] = -math.inf
        else:
            out[i] = np.float32(d)


def wall_field(world: World, resolution: float | None = None) -> WallField:
    """The distance field of ``world``'s static walls in its lidar plane (cached)."""
    cache = _FIELDS.setdefault(world, {})
    if resolution not in cache:
        height = float(world.laser_frame()[0][2])
        model, data = world.wall_scene
        footprints = wall_footprints(model, data, world.wall_geom_ids, height)
        key = (footprints_digest(footprints), resolution)
        field = _LAST_FIELD.get(key)
        if field is None:
            field = build_wall_field(footprints, resolution)
            _LAST_FIELD.clear()  # keep one: a big map's field is tens of MB
            _LAST_FIELD[key] = field
        cache[resolution] = field
    return cache[resolution]


def choose_mode(world: World, config: LidarConfig) -> str:
    """``exact`` or ``hybrid``: the configured mode, or for ``auto`` by the wall count, and
    between ``hybrid_lattice_above_walls`` and ``hybrid_above_walls`` walls by whether the
    wall field is exact (the walls lie on its lattice, as on an imported map)."""
    if config.mode != "auto":
        return config.mode
    walls = len(world.wall_geom_ids)
    if walls > config.hybrid_above_walls:
        return "hybrid"
    if walls <= config.hybrid_lattice_above_walls:
        return "exact"
    try:
        exact_field = wall_field(world, config.field_resolution).exact
    except UserInputError:  # a wall the field cannot represent: the exact cast only
        return "exact"
    return "hybrid" if exact_field else "exact"


class Lidar:
    """Scans the world from its ``lidar`` site."""

    def __init__(
        self, world: World, config: LidarConfig | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.world = world
        self.config = config or LidarConfig()
        if self.config.noise_std > 0.0 and rng is None:
            raise ValueError("a noisy lidar needs an explicit np.random.Generator (rng)")
        self.rng = rng
        a = self.config.angles()
        # (N, 3) unit beam directions in the sensor frame (x forward, y left).
        self._dirs = np.column_stack((np.cos(a), np.sin(a), np.zeros_like(a)))
        n = self.config.num_beams
        self._vec = np.empty(3 * n)
        self._geomid = np.empty(n, dtype=np.int32)
        self._dist = np.empty(n)
        self.mode = choose_mode(world, self.config)
        if self.mode == "hybrid" or world.culls_walls:
            if self.mode == "hybrid":
                self._field = wall_field(world, self.config.field_resolution)
            self._obstacles = ObstacleRays(world)
            self._obs_geomid = np.empty(n, dtype=np.int32)
            self._obs_dist = np.empty(n)

    @property
    def period(self) -> float:
        return self.config.period

    def world_rays(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The sweep's origin (3,) and (N, 3) unit directions in the world frame, now."""
        pos, rot = self.world.laser_frame()
        return pos, self._dirs @ rot.T

    def cast(self) -> NDArray[np.float64]:
        """Exact hit distances (m) of every beam, ``-1`` where nothing is hit within range."""
        cfg = self.config
        pos, dirs = self.world_rays()
        if self.mode == "hybrid":
            walls = self._field.cast(pos, dirs, cfg.range_max, self._dist)
        else:
            self._vec[:] = dirs.ravel()
            model, data = self.world.wall_scene  # all walls, even where the physics culls them
            mujoco.mj_multiRay(
                model, data, pos, self._vec, GEOMGROUP, True, -1,
                self._geomid, self._dist, None, cfg.num_beams, cfg.range_max,
            )
            if not self.world.culls_walls:  # one cast saw walls and obstacles alike
                return self._dist.copy()
            walls = self._dist
        if not self.world.obstacle_pool.in_use:  # nothing to cast the obstacle model for
            return walls.copy()
        return self._cast_hybrid(pos, dirs, walls)

    def _cast_hybrid(self, pos: NDArray[np.float64], dirs: NDArray[np.float64],
                     walls: NDArray[np.float64]) -> NDArray[np.float64]:
        """Each beam's nearer hit of ``walls`` (static) and the run-time obstacles."""
        cfg = self.config
        self._vec[:] = dirs.ravel()
        obs = self._obstacles.cast(pos, self._vec, cfg.num_beams, cfg.range_max,
                                   self._obs_geomid, self._obs_dist)
        nearer = (obs >= 0.0) & ((walls < 0.0) | (obs < walls))
        return np.where(nearer, obs, walls)

    def scan(self, stamp: float) -> Scan:
        """One sweep at sim time ``stamp`` (REP 117 out-of-range values)."""
        cfg = self.config
        dist = self.cast()
        noisy = cfg.noise_std > 0.0
        if noisy:
            assert self.rng is not None
            # Draw for every beam so the random stream does not depend on the scene.
            noise = self.rng.normal(0.0, cfg.noise_std, cfg.num_beams)
        else:
            noise = dist  # not read
        ranges = np.empty(cfg.num_beams, dtype=np.float32)
        _ranges(dist, noise, noisy, cfg.range_min, cfg.range_max, ranges)
        return Scan(
            stamp=stamp,
            angle_min=cfg.angle_min,
            angle_increment=cfg.angle_increment,
            range_min=cfg.range_min,
            range_max=cfg.range_max,
            ranges=ranges,
            time_increment=0.0,
            scan_time=cfg.period,
            frame_id=cfg.frame_id,
        )
