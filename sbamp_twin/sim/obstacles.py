"""Run-time obstacles without recompiling: a pool of pre-allocated mocap bodies.

Each slot is one mocap body carrying a box geom and a cylinder geom, both compiled at the
largest allowed size (so every bound MuJoCo precomputes at compile time, e.g. the body
BVH, stays conservative) and parked far below the floor with collisions off. Spawning a
slot resizes the geom it needs (``geom_size`` plus the tight ``geom_rbound`` and
``geom_aabb`` that the broad phase and ``mj_multiRay`` cull with), switches its collision
bits on, puts it in geom group 0 (the group the lidar sees) and moves the mocap body. The
other geom of the slot stays disabled in a hidden group.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeGuard

import mujoco
import numpy as np

from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import Obstacle, ObstacleShape, Pose2D

SHAPES: tuple[ObstacleShape, ...] = ("box", "cylinder")


def _is_shape(shape: str) -> TypeGuard[ObstacleShape]:
    return shape in SHAPES
LIDAR_GROUP = 0  # walls and run-time obstacles: the only group the lidar casts against
HIDDEN_GROUP = 5  # disabled obstacle geoms: invisible to the lidar and to renderers
WORLD_CONTYPE = 1  # TRACK CONTRACT: world geoms use contype=1 conaffinity=1
WORLD_CONAFFINITY = 1


@dataclass
class _Slot:
    body: int
    mocap: int
    geoms: dict[ObstacleShape, int]  # shape -> geom id
    parked: np.ndarray  # (3,) parking position
    obstacle: Obstacle | None = None


def add_obstacle_slots(
    spec: mujoco.MjSpec, slots: int, max_half_extent: float, height: float
) -> None:
    """Add ``slots`` parked mocap bodies (``obstacle_{i}``) to a world spec before compiling."""
    for i in range(slots):
        body = spec.worldbody.add_body(
            name=f"obstacle_{i}", mocap=True, pos=_parking(i, height).tolist()
        )
        common = dict(contype=WORLD_CONTYPE, conaffinity=WORLD_CONAFFINITY, group=LIDAR_GROUP,
                      rgba=[0.9, 0.6, 0.1, 1.0])
        body.add_geom(name=f"obstacle_{i}_box", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[max_half_extent, max_half_extent, 0.5 * height], **common)
        body.add_geom(name=f"obstacle_{i}_cylinder", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                      size=[max_half_extent, 0.5 * height, 0.0], **common)


def _parking(i: int, height: float) -> np.ndarray:
    # Far from any track and below the floor; spaced so parked slots never overlap.
    return np.array([-1.0e4 - 10.0 * i, -1.0e4, -10.0 - height])


class ObstaclePool:
    """Spawns, moves and removes obstacles in the slots made by ``add_obstacle_slots``."""

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, max_half_extent: float, height: float
    ) -> None:
        self._m = model
        self._d = data
        self._max = max_half_extent
        self._height = height
        self._slots: list[_Slot] = []
        i = 0
        while (body := mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obstacle_{i}")) >= 0:
            geoms = {
                s: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle_{i}_{s}")
                for s in SHAPES
            }
            self._slots.append(
                _Slot(body, int(model.body_mocapid[body]), geoms, _parking(i, height))
            )
            i += 1
        for slot in self._slots:
            self._park(slot)
        self._by_name: dict[str, _Slot] = {}

    @property
    def capacity(self) -> int:
        return len(self._slots)

    @property
    def in_use(self) -> bool:
        """True when at least one obstacle is spawned."""
        return bool(self._by_name)

    @property
    def geom_ids(self) -> list[int]:
        """Ids of the geoms of the obstacles in use (for clearance queries)."""
        return [
            s.geoms[s.obstacle.shape] for s in self._by_name.values() if s.obstacle is not None
        ]

    def spawn(
        self, name: str, shape: str, pose: Pose2D, half_extents: tuple[float, float]
    ) -> Obstacle:
        if name in self._by_name:
            raise UserInputError(f"an obstacle named {name!r} exists already; move or remove it")
        if not _is_shape(shape):
            raise UserInputError(f"obstacle {name!r}: shape must be one of {SHAPES}, got {shape!r}")
        hx, hy = (float(half_extents[0]), float(half_extents[1]))
        if shape == "cylinder":
            hy = hx
        if not (0.0 < hx <= self._max and 0.0 < hy <= self._max):
            raise UserInputError(
                f"obstacle {name!r}: half extents {half_extents} must be in (0, {self._max}] m "
                "(raise WorldConfig.max_obstacle_half_extent for larger obstacles)"
            )
        if not pose.is_finite():
            raise UserInputError(f"obstacle {name!r}: pose {pose} is not finite")
        free = [s for s in self._slots if s.obstacle is None]
        if not free:
            raise UserInputError(
                f"cannot spawn {name!r}: all {self.capacity} obstacle slots are in use "
                "(remove one, or raise WorldConfig.obstacle_slots)"
            )
        slot = free[0]
        self._enable(slot, shape, hx, hy)
        obstacle = Obstacle(name, shape, pose, (hx, hy))
        slot.obstacle = obstacle
        self._by_name[name] = slot
        self._place(slot, pose)
        return obstacle

    def move(self, name: str, pose: Pose2D) -> Obstacle:
        slot = self._get(name)
        assert slot.obstacle is not None
        if not pose.is_finite():
            raise UserInputError(f"obstacle {name!r}: pose {pose} is not finite")
        slot.obstacle = Obstacle(name, slot.obstacle.shape, pose, slot.obstacle.half_extents)
        self._place(slot, pose)
        return slot.obstacle

    def remove(self, name: str) -> None:
        slot = self._get(name)
        del self._by_name[name]
        self._park(slot)

    def obstacles(self) -> list[Obstacle]:
        return [s.obstacle for s in self._by_name.values() if s.obstacle is not None]

    def restore(self) -> None:
        """Re-place the obstacles in use after ``mj_resetData`` reset the mocap poses."""
        for slot in self._slots:
            if slot.obstacle is None:
                self._d.mocap_pos[slot.mocap] = slot.parked
            else:
                self._place(slot, slot.obstacle.pose)

    # -- internals ----------------------------------------------------------------------
    def _get(self, name: str) -> _Slot:
        try:
            return self._by_name[name]
        except KeyError:
            known = sorted(self._by_name) or "none"
            raise UserInputError(f"no obstacle named {name!r} (obstacles: {known})") from None

    def _place(self, slot: _Slot, pose: Pose2D) -> None:
        self._d.mocap_pos[slot.mocap] = (pose.x, pose.y, 0.5 * self._height)
        half = 0.5 * pose.theta
        self._d.mocap_quat[slot.mocap] = (math.cos(half), 0.0, 0.0, math.sin(half))

    def _enable(self, slot: _Slot, shape: ObstacleShape, hx: float, hy: float) -> None:
        m = self._m
        hz = 0.5 * self._height
        g = slot.geoms[shape]
        if shape == "box":
            m.geom_size[g] = (hx, hy, hz)
            m.geom_rbound[g] = math.sqrt(hx * hx + hy * hy + hz * hz)
            m.geom_aabb[g] = (0.0, 0.0, 0.0, hx, hy, hz)
        else:
            m.geom_size[g] = (hx, hz, 0.0)
            m.geom_rbound[g] = math.sqrt(hx * hx + hz * hz)
            m.geom_aabb[g] = (0.0, 0.0, 0.0, hx, hx, hz)
        m.geom_contype[g] = WORLD_CONTYPE
        m.geom_conaffinity[g] = WORLD_CONAFFINITY
        m.geom_group[g] = LIDAR_GROUP
        for other in SHAPES:
            if other != shape:
                self._disable(slot.geoms[other])
        self._body_collides(slot, True)

    def _body_collides(self, slot: _Slot, on: bool) -> None:
        # The broad phase skips a body whose compiled contype/conaffinity (the OR of its
        # geoms') are 0: a parked slot then costs no bounding box, sort or pair test.
        self._m.body_contype[slot.body] = WORLD_CONTYPE if on else 0
        self._m.body_conaffinity[slot.body] = WORLD_CONAFFINITY if on else 0

    def _disable(self, g: int) -> None:
        self._m.geom_contype[g] = 0
        self._m.geom_conaffinity[g] = 0
        self._m.geom_group[g] = HIDDEN_GROUP

    def _park(self, slot: _Slot) -> None:
        slot.obstacle = None
        for g in slot.geoms.values():
            self._disable(g)
        self._body_collides(slot, False)
        self._d.mocap_pos[slot.mocap] = slot.parked
        self._d.mocap_quat[slot.mocap] = (1.0, 0.0, 0.0, 0.0)
