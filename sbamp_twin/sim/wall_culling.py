"""Static walls that cost nothing per step: the physics collides only with the walls near
the car, while lidar and clearance still see every wall.

Measured on a 3,928-box imported ring (benchmarks/bench_stack.py): ``mj_step`` ~160 us
against ~35 us on the straightaway, of which ~90 us is ``mj_kinematics`` placing every
world geom and ~35 us the broad phase visiting them. Switching the far walls' collision
bits off saves nothing (both loops still visit every geom), so the walls leave the
physics model altogether:

- the **wall model** is the track alone (every wall, compiled once, never stepped) plus a
  hidden copy of the car's chassis box; the exact lidar and ``clearance`` run there, the
  chassis copy placed from the physics model before each distance query;
- the **physics model** keeps the track's floor and any non-box static geoms, and gets
  ``slots`` mocap bodies, each one box compiled at the largest wall size (so the bounds
  MuJoCo precomputes stay conservative, as in ``sim/obstacles.py``). A refresh copies the
  walls nearest the car into the slots (pose, size, tight bounds, contact parameters) and
  parks the rest of the slots with their collision bits off.

No contact is ever missed: a refresh at centre c takes every wall whose lower-bound
distance (planar centre distance minus its bounding radius) is within ``reach + margin``
of c, where ``reach`` bounds the chassis from the car's base (offset + bounding radius +
contact margins). Before every physics step the car's base is checked against c and a
refresh runs when it has moved more than ``margin``, so at every collision detection any
wall the chassis could touch is in a slot, whatever the speed (teleports and resets
refresh too). When more walls than slots lie that close, the nearest ``slots`` are taken
and the margin shrinks to what they cover (refreshes just come more often). Only if more
walls than slots lie within ``reach`` itself (never seen with the default 32 slots; 12
were too few on a tight ring of one-cell boxes) the nearest are taken at every step and
``overflows`` counts it: raise ``WorldConfig.wall_slots`` then.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from xml.etree import ElementTree

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from sbamp_twin.sim.obstacles import HIDDEN_GROUP, LIDAR_GROUP, WORLD_CONAFFINITY, WORLD_CONTYPE

_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
SLOT_PREFIX = "wallslot_"
PROXY = "chassis_proxy"
_PARK = np.array([-2.0e4, -2.0e4, -50.0])
# contact parameters copied from a wall into the slot that stands in for it
_PARAMS = ("geom_friction", "geom_solref", "geom_solimp", "geom_solmix", "geom_margin",
           "geom_gap", "geom_condim", "geom_priority")


def static_box_walls(model: mujoco.MjModel) -> NDArray[np.int64]:
    """Ids of the world body's box geoms in the lidar group (the cullable walls)."""
    g = np.arange(model.ngeom)
    keep = ((model.geom_bodyid == 0) & (model.geom_group == LIDAR_GROUP)
            & (model.geom_type == _BOX))
    return g[keep].astype(np.int64)


def _is_box_wall(geom: mujoco.MjsGeom) -> bool:
    return int(geom.type) == _BOX and geom.group == LIDAR_GROUP


def box_walls(spec: mujoco.MjSpec) -> tuple[set[str], NDArray[np.float64]]:
    """Names and (n, 3) half extents of the world body's box geoms in the lidar group: the
    walls culling may take out of the physics model."""
    geoms = [geom for geom in spec.worldbody.geoms if _is_box_wall(geom)]
    sizes = np.asarray([list(geom.size) for geom in geoms], dtype=np.float64)
    return {geom.name for geom in geoms}, sizes.reshape(-1, 3)


class WallModel:
    """Every wall of a track in a model of its own, for exact rays and distances."""

    def __init__(self, track_xml: str, chassis_size: NDArray[np.float64]) -> None:
        spec = mujoco.MjSpec.from_file(track_xml)
        spec.worldbody.add_geom(name=PROXY, type=mujoco.mjtGeom.mjGEOM_BOX,
                                size=[float(v) for v in chassis_size], contype=0,
                                conaffinity=0, group=HIDDEN_GROUP, pos=_PARK.tolist())
        self.model: mujoco.MjModel = spec.compile()
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)  # the walls never move: placed once
        self.proxy = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, PROXY)
        m = self.model
        g = np.arange(m.ngeom)
        self.static_ids = g[(m.geom_bodyid == 0) & (m.geom_group == LIDAR_GROUP)
                            & (m.geom_type != _PLANE)].astype(np.int64)
        self.box_ids = static_box_walls(m)

    def place_proxy(self, xpos: NDArray[np.float64], xmat: NDArray[np.float64]) -> None:
        """Put the chassis copy where the physics model's chassis is now."""
        self.data.geom_xpos[self.proxy] = xpos
        self.data.geom_xmat[self.proxy] = xmat


def track_spec_without(track_xml: Path, names: set[str]) -> mujoco.MjSpec | None:
    """The track's spec without the world body's geoms named ``names``; None when the file
    cannot be filtered faithfully (includes, or a cullable wall without a name).

    The geoms are dropped from the XML before parsing: ``MjSpec.delete`` costs ~30 ms per
    geom (measured), minutes for an imported map.
    """
    if "" in names:
        return None
    root = ElementTree.parse(track_xml).getroot()
    if any(True for _ in root.iter("include")):
        return None
    dropped = 0
    for body in root.iter("worldbody"):
        for geom in list(body.findall("geom")):
            if geom.get("name") in names:
                body.remove(geom)
                dropped += 1
    if dropped != len(names):
        return None
    spec = mujoco.MjSpec.from_string(ElementTree.tostring(root, encoding="unicode"))
    spec.modelfiledir = str(track_xml.parent) + os.sep  # assets resolve as from the file
    return spec


def add_wall_slots(spec: mujoco.MjSpec, slots: int, half_extents: NDArray[np.float64]) -> None:
    """``slots`` parked mocap boxes (``wallslot_{i}``) compiled at the largest wall size."""
    for i in range(slots):
        body = spec.worldbody.add_body(name=f"{SLOT_PREFIX}{i}", mocap=True,
                                       pos=(_PARK + np.array([0.0, 10.0 * i, 0.0])).tolist())
        body.add_geom(name=f"{SLOT_PREFIX}{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[float(v) for v in half_extents], contype=WORLD_CONTYPE,
                      conaffinity=WORLD_CONAFFINITY, group=HIDDEN_GROUP,
                      rgba=[0.55, 0.55, 0.6, 1.0])


class WallSlots:
    """Keeps the walls near the car in the physics model's slots (see the module doc)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, walls: WallModel,
                 reach: float, margin: float) -> None:
        self._m, self._d = model, data
        wm, wd, ids = walls.model, walls.data, walls.box_ids
        self._xy = wd.geom_xpos[ids, :2].copy()
        self._rbound = wm.geom_rbound[ids].copy()
        self._rbound_max = float(self._rbound.max(initial=0.0)) * (1.0 + 1e-9) + 1e-9
        self._tree = cKDTree(self._xy)  # a refresh looks only at the walls near the car
        self._pos = wd.geom_xpos[ids].copy()
        self._quat = np.empty((len(ids), 4))
        for k, g in enumerate(ids):
            mujoco.mju_mat2Quat(self._quat[k], wd.geom_xmat[g])
        self._size = wm.geom_size[ids].copy()
        self._aabb = wm.geom_aabb[ids].copy()
        self._params = {p: getattr(wm, p)[ids].copy() for p in _PARAMS}
        n = 0
        while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{SLOT_PREFIX}{n}") >= 0:
            n += 1
        self.geoms = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM,
                                                 f"{SLOT_PREFIX}{i}") for i in range(n)],
                              dtype=np.int64)
        self._mocap = np.array([model.body_mocapid[model.geom_bodyid[g]] for g in self.geoms],
                               dtype=np.int64)
        self._bodies = model.geom_bodyid[self.geoms].astype(np.int64)
        self._park = _PARK + np.outer(np.arange(n), [0.0, 10.0, 0.0])
        self.reach = reach
        self.margin = margin
        self.centre = (math.inf, math.inf)
        self.radius2 = -1.0  # squared distance the base may move before the next refresh
        # (centre x, centre y, radius2, 1): what the compiled step loop checks before each
        # step (sim/step_loop.py), kept in step with centre and radius2
        self.window = np.array([math.inf, math.inf, -1.0, 1.0])
        self.refreshes = 0
        self.overflows = 0  # refreshes that found more walls within reach than slots
        self.active: NDArray[np.int64] = np.zeros(0, dtype=np.int64)  # wall indices in slots

    def refresh(self, x: float, y: float) -> None:
        """Fill the slots with the walls that could touch the chassis while the base stays
        within the (possibly shrunk) margin of (x, y)."""
        m, d, k = self._m, self._d, len(self.geoms)
        # candidates from the k-d tree of wall centres: a superset of the walls within
        # reach + margin, in index order, so `near` is what a pass over every wall finds
        cand = np.sort(np.asarray(self._tree.query_ball_point(
            (x, y), self.reach + self.margin + self._rbound_max), dtype=np.int64))
        lower = np.hypot(self._xy[cand, 0] - x, self._xy[cand, 1] - y) - self._rbound[cand]
        keep = lower <= self.reach + self.margin
        near, lower = cand[keep], lower[keep]
        margin = self.margin
        if near.size > k:
            order = np.argsort(lower, kind="stable")
            near, nxt = near[order[:k]], order[k]
            margin = 0.999 * (float(lower[nxt]) - self.reach)  # next wall strictly beyond
            if margin <= 0.0:  # more walls within reach than slots: the nearest, every step
                margin = 0.0
                self.overflows += 1
        s = self.geoms[:near.size]
        m.geom_size[s] = self._size[near]
        m.geom_rbound[s] = self._rbound[near]
        m.geom_aabb[s] = self._aabb[near]
        for p, values in self._params.items():
            getattr(m, p)[s] = values[near]
        m.geom_contype[s] = WORLD_CONTYPE
        m.geom_conaffinity[s] = WORLD_CONAFFINITY
        # the body bits too: the broad phase skips a body whose bits are 0 (no bounding
        # box, sort or pair test for a parked slot; it never had a contact)
        m.body_contype[self._bodies[:near.size]] = WORLD_CONTYPE
        m.body_conaffinity[self._bodies[:near.size]] = WORLD_CONAFFINITY
        mocap = self._mocap[:near.size]
        d.mocap_pos[mocap] = self._pos[near]
        d.mocap_quat[mocap] = self._quat[near]
        rest = self.geoms[near.size:]
        m.geom_contype[rest] = 0
        m.geom_conaffinity[rest] = 0
        m.body_contype[self._bodies[near.size:]] = 0
        m.body_conaffinity[self._bodies[near.size:]] = 0
        d.mocap_pos[self._mocap[near.size:]] = self._park[near.size:]
        self.active = near
        self.centre = (x, y)
        self.radius2 = margin * margin
        self.window[:3] = (x, y, self.radius2)
        self.refreshes += 1
