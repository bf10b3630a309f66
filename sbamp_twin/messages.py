"""Typed messages exchanged by every part of sbamp-twin.

These are the only types that cross module boundaries: the simulator and the ROS 2
bridge produce them, the planning and control stack consumes them, the recorders log
them. They are plain frozen dataclasses over numpy arrays; no MuJoCo or ROS type ever
appears here, so the stack runs unchanged in simulation, on the car and in replay.

Conventions (ROS REP 103 / REP 105):
- SI units, right-handed frames, x forward, y left, angles in radians, CCW positive.
- ``map`` is the fixed world frame; ``base_link`` sits at the centre of the rear axle on
  the ground plane (the reference point of the kinematic bicycle model
  x' = v cos(theta), y' = v sin(theta), theta' = v / L tan(delta)); ``laser`` is the lidar.
- Times (``stamp``) are seconds of sim time (or ROS time on the car), as floats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

Arm = Literal["sbamp", "rrt_pure_pursuit", "policy"]
"""Which controller drives the car: SBAMP, the RRT* + pure-pursuit baseline, or an outside
policy (``runtime/policy_arm.py``)."""
CommandSource = Literal["sbamp", "rrt_pure_pursuit", "policy", "excitation", "external"]
"""Who decided a drive command (``ControllerState.arm``): one of the ``Arm`` s, the
calibration's excitation drive (``sim/excitation.py``), or an outside stack driving the
twin through the ROS bridge (``bridge/run.py``)."""
PlanStatus = Literal["solved", "no_path", "start_in_collision", "goal_in_collision",
                     "goal_off_map", "start_off_map"]
"""Why a planning cycle ended as it did (see ``PlanResult``)."""
ObstacleShape = Literal["box", "cylinder"]


def wrap_angle(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A planar pose: position (m) and heading (rad) of a frame in its parent frame."""

    x: float
    y: float
    theta: float

    @property
    def xy(self) -> FloatArray:
        return np.array([self.x, self.y], dtype=np.float64)

    def as_array(self) -> FloatArray:
        return np.array([self.x, self.y, self.theta], dtype=np.float64)

    def is_finite(self) -> bool:
        return math.isfinite(self.x) and math.isfinite(self.y) and math.isfinite(self.theta)

    def compose(self, other: Pose2D) -> Pose2D:
        """``self * other``: the pose ``other`` (given in this frame) in the parent frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap_angle(self.theta + other.theta),
        )

    def inverse(self) -> Pose2D:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(-c * self.x - s * self.y, s * self.x - c * self.y, wrap_angle(-self.theta))

    def transform_points(self, points: FloatArray) -> FloatArray:
        """Map (N, 2) points from this frame into the parent frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        rot = np.array([[c, -s], [s, c]])
        return np.asarray(points, dtype=np.float64) @ rot.T + self.xy


@dataclass(frozen=True, slots=True)
class Twist2D:
    """Planar velocity of ``base_link`` expressed in ``base_link``: forward and lateral
    speed (m/s) and yaw rate (rad/s)."""

    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0


@dataclass(frozen=True, slots=True)
class Odometry:
    """Pose of ``base_link`` in ``map`` and its twist in ``base_link`` (nav_msgs/Odometry)."""

    stamp: float
    pose: Pose2D
    twist: Twist2D = field(default_factory=Twist2D)
    frame_id: str = "map"
    child_frame_id: str = "base_link"


@dataclass(frozen=True, slots=True)
class Scan:
    """One planar lidar sweep (sensor_msgs/LaserScan semantics).

    ``ranges[i]`` is the distance along the beam at ``angle_min + i * angle_increment`` in
    the ``laser`` frame. Following REP 117: a beam with no return within ``range_max`` is
    ``+inf``; a return closer than ``range_min`` is ``-inf``; an invalid reading is ``nan``.
    Consumers must therefore treat any value outside [range_min, range_max] as "no hit".
    """

    stamp: float
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: NDArray[np.float32]
    time_increment: float = 0.0
    scan_time: float = 0.0
    frame_id: str = "laser"

    @property
    def num_beams(self) -> int:
        return int(self.ranges.shape[0])

    @property
    def angle_max(self) -> float:
        return self.angle_min + (self.num_beams - 1) * self.angle_increment

    def angles(self) -> FloatArray:
        return self.angle_min + self.angle_increment * np.arange(self.num_beams, dtype=np.float64)

    def valid_mask(self) -> NDArray[np.bool_]:
        r = self.ranges
        return np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max)

    def points(self) -> FloatArray:
        """(M, 2) end points of the valid beams in the ``laser`` frame."""
        mask = self.valid_mask()
        a = self.angles()[mask]
        r = self.ranges[mask].astype(np.float64)
        return np.column_stack((r * np.cos(a), r * np.sin(a)))


@dataclass(frozen=True, slots=True)
class DriveCommand:
    """An Ackermann drive command (ackermann_msgs/AckermannDrive): speed of the rear axle
    (m/s, negative is reverse) and the bicycle-model front steering angle (rad, left +)."""

    stamp: float
    speed: float
    steering_angle: float
    acceleration: float = 0.0
    steering_angle_velocity: float = 0.0


@dataclass(frozen=True, slots=True)
class OccupancyGrid:
    """A map-frame occupancy grid (nav_msgs/OccupancyGrid semantics).

    ``data`` is int8 of shape (height, width), row-major with row index = y: cell (r, c)
    covers x in [origin.x + c*res, origin.x + (c+1)*res) and likewise for y. Values:
    -1 unknown, 0 free ... 100 occupied. ``origin`` is the pose of cell (0, 0)'s corner;
    sbamp-twin only produces axis-aligned grids (origin.theta == 0).
    """

    stamp: float
    resolution: float
    origin: Pose2D
    data: NDArray[np.int8]
    frame_id: str = "map"

    @property
    def height(self) -> int:
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        return int(self.data.shape[1])

    def world_to_cell(self, points: FloatArray) -> NDArray[np.int64]:
        """(N, 2) world points -> (N, 2) integer (row, col); may lie outside the grid."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        col = np.floor((p[:, 0] - self.origin.x) / self.resolution).astype(np.int64)
        row = np.floor((p[:, 1] - self.origin.y) / self.resolution).astype(np.int64)
        return np.column_stack((row, col))

    def cell_to_world(self, cells: NDArray[np.int64]) -> FloatArray:
        """(N, 2) (row, col) -> (N, 2) world coordinates of the cell centres."""
        c = np.atleast_2d(np.asarray(cells))
        x = self.origin.x + (c[:, 1] + 0.5) * self.resolution
        y = self.origin.y + (c[:, 0] + 0.5) * self.resolution
        return np.column_stack((x, y))


@dataclass(frozen=True, slots=True)
class Path:
    """A planned path in ``map``: (N, 2) waypoints from the car to the goal (nav_msgs/Path)."""

    stamp: float
    points: FloatArray
    frame_id: str = "map"

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def length(self) -> float:
        if len(self) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


@dataclass(frozen=True, slots=True)
class Waypoint:
    """The goal chosen on the track centerline (the paper's next_waypoint_node output).

    ``index`` is the centerline index; ``ambiguous`` is set when the re-localisation had
    several plausible answers (e.g. after a large rotation: "waypoint misidentification").
    """

    stamp: float
    x: float
    y: float
    index: int
    ambiguous: bool = False
    frame_id: str = "map"

    @property
    def xy(self) -> FloatArray:
        return np.array([self.x, self.y], dtype=np.float64)


@dataclass(frozen=True, slots=True)
class PlanResult:
    """The output of one RRT* planning cycle.

    ``path`` is None when no path was found yet; ``status`` says why ("solved", "no_path",
    "start_in_collision", "goal_in_collision", "goal_off_map", "start_off_map").
    ``stamp`` is the time of the inputs the plan was computed from. With
    "start_in_collision" a path may still come back: its first edge escapes from the car
    (inside the inflated obstacles, e.g. pushed near a wall) to the nearest free cell.
    """

    stamp: float
    status: PlanStatus
    path: Path | None
    goal: FloatArray
    iterations: int = 0
    tree_size: int = 0
    compute_time_s: float = 0.0
    cost: float = math.inf
    # (E, 2, 2) tree edges (parent xy, child xy), for visualisation only; may be empty.
    tree_edges: FloatArray = field(default_factory=lambda: np.zeros((0, 2, 2)))

    @property
    def solved(self) -> bool:
        return self.path is not None


@dataclass(frozen=True, slots=True)
class ControllerState:
    """What a controller decided at one control step, for metrics and logging.

    ``valid_reference`` is False when the controller had nothing to track (no path yet,
    or the pure-pursuit baseline with no valid path): the command is then a stop.
    """

    stamp: float
    arm: CommandSource
    valid_reference: bool
    desired_velocity: FloatArray = field(default_factory=lambda: np.zeros(2))
    attractor: FloatArray | None = None
    segment: FloatArray | None = None  # (2, 2): segment start, segment goal
    lyapunov: float = math.nan  # V(xi) = |xi - x*|^2
    reversing: bool = False
    # The DS field sampled around the car: (M, 2) points and (M, 2) velocities.
    field_points: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    field_vectors: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A static or run-time obstacle seen from above: a box (half extents) or a cylinder
    (radius in ``half_extents[0]``), centred at ``pose``."""

    name: str
    shape: ObstacleShape
    pose: Pose2D
    half_extents: tuple[float, float]

    def outline(self, segments: int = 24) -> FloatArray:
        """(K, 2) corners of the footprint in the parent frame (a polygon for cylinders)."""
        if self.shape == "cylinder":
            a = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
            r = self.half_extents[0]
            return np.column_stack((r * np.cos(a), r * np.sin(a))) + self.pose.xy
        hx, hy = self.half_extents
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        return self.pose.transform_points(local)


class FreeSpace(Protocol):
    """Read-only collision queries on the inflated occupancy grid (a snapshot).

    Implemented by ``planning.occupancy_grid.CollisionMap``; controllers depend only on
    this protocol, so they can be tested against analytic worlds.
    """

    def points_free(self, xy: FloatArray) -> NDArray[np.bool_]:
        """(N, 2) points -> (N,) True where the inflated grid is free (off-map is not free)."""
        ...

    def segment_free(self, a: FloatArray, b: FloatArray) -> bool:
        """True if the straight segment a -> b lies entirely in inflated free space."""
        ...

    def clearance(self, xy: FloatArray) -> FloatArray:
        """(N, 2) points -> (N,) distance (m) to the nearest occupied cell (not inflated)."""
        ...
