"""The Stack: the paper's five nodes as one backend-agnostic object.

The simulator's scheduler, the ROS 2 node and log replay all drive this same object with
typed messages. Planning is split in three calls so each backend can place the compute
where it belongs: ``plan_request`` takes a snapshot (pose, goal, collision map),
``run_planner`` does the pure compute (in sim: at once, delivered after a modelled
latency; on the car: in its own thread), ``on_plan`` delivers the result.

Thread safety (the car's node calls from three threads: sensors, control timer, planner).
Two locks, so nothing slow ever sits in front of a control step:

- ``_lock`` guards what ``control`` reads: the latest odometry, the safety layer, the
  controller and the current collision map. Every holder is short (microseconds).
- ``_map_lock`` guards the mapping side: fusing a scan into the grid, building the
  inflated collision map and choosing the next waypoint (milliseconds each).

``run_planner`` touches only the planner's own tree and the frozen snapshot, and the
controller's ``prepare_plan`` (the SEDS fits) only its configuration, so both run without
a lock; ``on_plan`` then adopts the prepared plan under ``_lock``. The lock order is
``_map_lock`` before ``_lock``, never the other way.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from sbamp_twin.centerline import Centerline
from sbamp_twin.controllers.base import Controller
from sbamp_twin.controllers.pure_pursuit import PurePursuitController
from sbamp_twin.controllers.safety import SafetyLayer
from sbamp_twin.controllers.sbamp import SbampController
from sbamp_twin.messages import (
    ControllerState,
    DriveCommand,
    OccupancyGrid,
    Odometry,
    PlanResult,
    Pose2D,
    Scan,
    Waypoint,
)
from sbamp_twin.planning.next_waypoint import NextWaypointSelector
from sbamp_twin.planning.occupancy_grid import CollisionMap, OccupancyGridMapper
from sbamp_twin.planning.rrt_star import RRTStar
from sbamp_twin.planning.speed_profile import plan_horizon
from sbamp_twin.runtime.config import StackConfig


@dataclass(frozen=True)
class PlanRequest:
    """Everything a planning cycle needs, frozen at the time it starts."""

    stamp: float
    start: Pose2D
    waypoint: Waypoint
    free: CollisionMap


def make_controller(config: StackConfig, seed: int) -> Controller:
    """The arm's controller; both arms follow the same speed profile along the plan."""
    if config.arm == "sbamp":
        return SbampController(config.controller, config.car, seed=seed,
                               speed_profile=config.speed_profile)
    if config.arm == "rrt_pure_pursuit":
        return PurePursuitController(config.pure_pursuit, config.car,
                                     speed_profile=config.speed_profile)
    raise ValueError(f"unknown arm {config.arm!r} (allowed: sbamp, rrt_pure_pursuit)")


class Stack:
    def __init__(
        self,
        config: StackConfig,
        centerline: Centerline,
        *,
        bounds: tuple[float, float, float, float] | None = None,
        prior: OccupancyGrid | None = None,
        seed: int = 0,
    ) -> None:
        self.config = config
        self.centerline = centerline
        self._bounds, self._prior, self._seed = bounds, prior, seed
        self._lidar_mount = Pose2D(config.car.lidar_x, 0.0, 0.0)
        self._lock = threading.Lock()  # what control reads (see the module doc)
        self._map_lock = threading.Lock()  # mapper and waypoint selector
        self._build()

    def _build(self) -> None:
        config = self.config
        self.mapper = OccupancyGridMapper(config.grid, bounds=self._bounds, prior=self._prior)
        self.selector = NextWaypointSelector(self.centerline, config.waypoint)
        # Independent streams for planner and controller: changing one never reseeds the other.
        planner_seed, controller_seed = np.random.SeedSequence(self._seed).spawn(2)
        self.planner = RRTStar(config.planner, rng=np.random.default_rng(planner_seed))
        self.controller = make_controller(config, int(controller_seed.generate_state(1)[0]))
        self.safety = SafetyLayer(config.safety, config.car)
        self._odom: Odometry | None = None
        self._free: CollisionMap | None = None

    def restart(self) -> None:
        """The Stack as built: map, plan, controller and safety state, inputs all forgotten.
        For a clock that jumped back (a restarted simulator, a bag played in a loop): what
        they hold is stamped in a future that will not come (the controller's dwell timer
        would wait for it). A planning cycle running meanwhile finishes on the old planner;
        its caller drops the result."""
        with self._map_lock, self._lock:
            self._build()

    # -- inputs ---------------------------------------------------------------------------
    def on_odometry(self, odom: Odometry) -> None:
        """Odometry the safety layer refuses (non-finite, older) never reaches the map,
        the waypoint selector, the planner or the controller."""
        with self._lock:
            if self.safety.on_odometry(odom):
                self._odom = odom

    def on_scan(self, scan: Scan) -> None:
        """Fuse a usable scan at the latest odometry pose (dropped until odometry arrived);
        a scan the safety layer refuses never reaches the map."""
        with self._map_lock:  # scans are fused in arrival order
            with self._lock:
                usable = self.safety.on_scan(scan).usable
                odom = self._odom
            if not usable or odom is None or not odom.pose.is_finite():
                return
            self.mapper.update(scan, odom.pose.compose(self._lidar_mount))
            car = self.config.car  # nothing can be where the car is (see clear_footprint)
            self.mapper.clear_footprint(odom.pose, car.rear_overhang,
                                        car.length - car.rear_overhang, car.half_width)

    # -- planning -------------------------------------------------------------------------
    def plan_request(self, t: float) -> PlanRequest | None:
        with self._map_lock:
            with self._lock:
                odom = self._odom
            if odom is None or not odom.pose.is_finite():
                return None
            free = self.mapper.collision_map()
            with self._lock:
                self._free = free
            waypoint = self.selector.select(odom, free, self._horizon(odom))
        return PlanRequest(stamp=t, start=odom.pose, waypoint=waypoint, free=free)

    def _horizon(self, odom: Odometry) -> float:
        """How far ahead to plan: the stopping distance, reaction distance and margin at the
        speed the car may reach before the next plan (never more than the nominal speed)."""
        cfg = self.config
        v_now = abs(odom.twist.vx) if np.isfinite(odom.twist.vx) else cfg.nominal_speed
        v = min(cfg.nominal_speed, v_now + cfg.car.max_accel * cfg.speed_profile.reaction_s)
        return plan_horizon(cfg.speed_profile, cfg.car, v)

    def run_planner(self, request: PlanRequest) -> PlanResult:
        return self.planner.plan(request.start, request.waypoint.xy, request.free, request.stamp)

    def on_plan(self, result: PlanResult) -> None:
        prepared = self.controller.prepare_plan(result)  # the fits: no lock (module doc)
        with self._lock:
            self.controller.adopt_plan(prepared, self._free)

    def grid_message(self, stamp: float) -> OccupancyGrid:
        with self._map_lock:
            return self.mapper.message(stamp)

    # -- control --------------------------------------------------------------------------
    def control(self, t: float) -> tuple[DriveCommand, ControllerState]:
        """One control step: the arm's command, then the safety layer."""
        with self._lock:
            odom = self._odom
            if odom is None:
                state = ControllerState(stamp=t, arm=self.config.arm, valid_reference=False)
                return self.safety.filter(DriveCommand(t, 0.0, 0.0), t), state
            command, state = self.controller.compute(odom, self._free, t)
            return self.safety.filter(command, t), state

