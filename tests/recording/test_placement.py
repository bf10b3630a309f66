"""Where the viewers will draw what we record, computed from their documented conventions.

These tests do not read our arrays back as they were sent: they take the recorded
components and place them the way the viewer does, then compare with the world.

Rerun 0.41 (docs of ``rr.GridMap``, ``rr.Points3D``, ``rr.Transform3D``; viewer source
``re_view_spatial/src/visualizers/grid_map.rs``):
- an entity's positions are in its own frame, which is its parent's frame composed with
  the entity's ``Transform3D`` (translation, then rotation by the quaternion);
- ``GridMap``: ``translation`` / ``quaternion`` are the pose of the image's lower-left
  corner; the image is row-major with row 0 at the top, so pixel (r, c) of an H-row image
  with cell size s has its centre at local ((c + 0.5) s, (H - 1 - r + 0.5) s).
ROS ``nav_msgs/OccupancyGrid`` (its .msg and REP 103; what Foxglove and RViz follow):
``data`` is row-major starting with cell (0, 0), ``info.origin`` is the pose of cell (0, 0)'s
corner, so cell (i, j) has its centre at origin + R(yaw) ((j + 0.5) res, (i + 0.5) res).
``sensor_msgs/LaserScan``: beam k at ``angle_min + k angle_increment`` in ``header.frame_id``,
placed in the map through /tf (map -> base_link) and /tf_static (base_link -> laser).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from sbamp_twin.messages import Obstacle, OccupancyGrid, Pose2D, Scan
from sbamp_twin.params import F1TENTH
from sbamp_twin.recording.base import StaticScene
from sbamp_twin.recording.mcap import McapRecorder
from sbamp_twin.recording.rerun import RerunRecorder
from sbamp_twin.recording.rerun_convert import POSITION_QUANTUM_M

RES = 0.1
ORIGIN = Pose2D(-1.0, -2.0, 0.0)
SHAPE = (40, 120)  # rows (y), cols (x): a 12 m x 4 m grid, not symmetric about y = 0


# --------------------------------------------------------------------- the conventions


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (N, 3) vectors by the xyzw quaternion q."""
    x, y, z, w = (float(c) for c in q)
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    return np.asarray(v, dtype=np.float64) @ r.T


def rerun_gridmap_cells(row: dict) -> tuple[np.ndarray, np.ndarray]:
    """(values (N,), world centres (N, 3)) of every pixel of a recorded GridMap row."""
    fmt = row["GridMap:format"]
    w, h = int(fmt["width"]), int(fmt["height"])
    data = np.asarray(row["GridMap:data"], dtype=np.uint8).reshape(h, w)
    s = float(row["GridMap:cell_size"])
    r, c = np.mgrid[0:h, 0:w]
    local = np.column_stack(((c.ravel() + 0.5) * s, (h - 1 - r.ravel() + 0.5) * s, 0 * r.ravel()))
    world = _quat_rotate(np.asarray(row["GridMap:quaternion"]), local)
    world += np.asarray(row["GridMap:translation"])
    return data.ravel().view(np.int8), world


def ros_grid_cells(msg) -> tuple[np.ndarray, np.ndarray]:
    """(values (N,), world centres (N, 2)) of a nav_msgs/OccupancyGrid, by the ROS rule."""
    info = msg.info
    w, h = int(info.width), int(info.height)
    data = np.asarray(msg.data, dtype=np.int8).reshape(h, w)
    i, j = np.mgrid[0:h, 0:w]
    o = info.origin
    yaw = 2.0 * math.atan2(o.orientation.z, o.orientation.w)
    lx, ly = (j.ravel() + 0.5) * info.resolution, (i.ravel() + 0.5) * info.resolution
    cy, sy = math.cos(yaw), math.sin(yaw)
    world = np.column_stack(
        (o.position.x + cy * lx - sy * ly, o.position.y + sy * lx + cy * ly)
    )
    return data.ravel(), world


# --------------------------------------------------------------------- reading back


def _rrd_rows(path: Path, entity: str) -> tuple[dict, list[tuple[float, dict]]]:
    """(static components, [(sim_time s, components) per temporal row]) of one entity."""
    from rerun.chunk import RrdReader

    static: dict = {}
    rows: list[tuple[float, dict]] = []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        comps = [n for n in batch.column_names if ":" in n]
        values = {n: batch.column(n).to_pylist() for n in comps}
        if chunk.is_static:
            static.update({n: v[-1][0] for n, v in values.items() if v[-1]})
            continue
        times = batch.column("sim_time").cast(pa.int64()).to_pylist()
        for k, t_ns in enumerate(times):
            comp = {n: (v[k][0] if len(v[k]) == 1 else v[k]) for n, v in values.items() if v[k]}
            rows.append((t_ns * 1e-9, comp))
    rows.sort(key=lambda r: r[0])
    return static, rows


def _latest(rows: list[tuple[float, dict]], t: float) -> dict:
    """Latest-at query: the last row at or before ``t`` (what the viewer shows at ``t``)."""
    before = [comp for tt, comp in rows if tt <= t + 1e-12]
    assert before, f"nothing logged at or before t={t}"
    return before[-1]


def _scene() -> StaticScene:
    walls = [
        Obstacle("left", "box", Pose2D(5.0, 1.0, 0.0), (6.0, 0.05)),  # inner face y = 0.95
        Obstacle("right", "box", Pose2D(5.0, -1.0, 0.0), (6.0, 0.05)),
    ]
    line = np.column_stack((np.linspace(0.0, 10.0, 11), np.zeros(11)))
    return StaticScene("placement", walls, line, False, F1TENTH, (-1.0, -2.0, 11.0, 2.0))


def _grid_with(points: np.ndarray) -> OccupancyGrid:
    grid = OccupancyGrid(0.0, RES, ORIGIN, np.zeros(SHAPE, dtype=np.int8))
    rc = grid.world_to_cell(points)
    grid.data[rc[:, 0], rc[:, 1]] = 100
    return grid


def _wall_scan(laser: Pose2D, wall_y: float) -> tuple[Scan, np.ndarray]:
    """Five beams that hit the wall y = ``wall_y`` (> laser.y), and where they hit."""
    world_angles = np.linspace(0.6, 2.5, 5)  # all pointing up (+y)
    ranges = ((wall_y - laser.y) / np.sin(world_angles)).astype(np.float32)
    beam = world_angles - laser.theta
    scan = Scan(0.0, float(beam[0]), float(beam[1] - beam[0]), 0.05, 25.0, ranges)
    hits = np.column_stack(
        (laser.x + ranges * np.cos(world_angles), laser.y + ranges * np.sin(world_angles))
    )
    return scan, hits


# --------------------------------------------------------------------- Rerun


def test_rerun_draws_an_occupied_cell_at_its_world_point(tmp_path: Path) -> None:
    point = np.array([[2.05, 0.75]])  # above the centerline, off the grid's middle row
    rec = RerunRecorder(tmp_path)
    rec.begin(_scene())
    rec.set_time(0.5, 500)
    rec.log_grid(_grid_with(point))
    rec.close()
    _, rows = _rrd_rows(tmp_path / "recording.rrd", "/map/grid")
    values, world = rerun_gridmap_cells(_latest(rows, 0.5))
    drawn = world[values == 100]
    assert len(drawn) == 1
    np.testing.assert_allclose(drawn[0, :2], point[0], atol=1e-6)


def test_rerun_draws_a_mapped_box_on_its_own_side(tmp_path: Path) -> None:
    """The planner's own mapper sees a box left of the car (y > 0): the viewer must draw its
    occupied cells there, not mirrored about the grid's middle."""
    from sbamp_twin.planning.occupancy_grid import GridConfig, OccupancyGridMapper

    # A box face at x = 2.8 spanning y in [0.4, 0.8], seen by a laser at the origin.
    angles = np.linspace(math.atan2(0.42, 2.8), math.atan2(0.78, 2.8), 20)
    ranges = (2.8 / np.cos(angles)).astype(np.float32)
    scan = Scan(0.0, float(angles[0]), float(angles[1] - angles[0]), 0.05, 25.0, ranges)
    mapper = OccupancyGridMapper(GridConfig(resolution=RES), bounds=(-1.0, -2.0, 11.0, 2.0))
    mapper.update(scan, Pose2D(0.0, 0.0, 0.0))
    rec = RerunRecorder(tmp_path)
    rec.begin(_scene())
    rec.set_time(0.25, 250)
    rec.log_grid(mapper.message(0.25))
    rec.close()
    _, rows = _rrd_rows(tmp_path / "recording.rrd", "/map/grid")
    values, world = rerun_gridmap_cells(_latest(rows, 0.25))
    drawn = world[values >= GridConfig().occupied_percent]
    assert len(drawn) >= 3
    assert np.all(np.abs(drawn[:, 0] - 2.8) <= RES + 1e-9)
    assert np.all((drawn[:, 1] >= 0.4 - RES) & (drawn[:, 1] <= 0.8 + RES))


def test_rerun_draws_scan_hits_on_the_wall_they_hit(tmp_path: Path) -> None:
    laser = Pose2D(1.3, -0.2, 0.7)
    scan, hits = _wall_scan(laser, 0.95)
    rec = RerunRecorder(tmp_path)
    rec.begin(_scene())
    rec.set_time(1.0, 1000)
    rec.log_scan(scan, laser)
    rec.close()
    _, rows = _rrd_rows(tmp_path / "recording.rrd", "/map/scan")
    drawn = np.asarray(_latest(rows, 1.0)["Points3D:positions"], dtype=np.float64)
    # on the wall's inner face, to the ~1 mm grid the hits are drawn on
    atol = 0.5 * POSITION_QUANTUM_M + 1e-6
    np.testing.assert_allclose(drawn[:, 1], 0.95, atol=atol)
    np.testing.assert_allclose(drawn[:, :2], hits, atol=atol)
    np.testing.assert_array_equal(np.rint(drawn[:, :2] / POSITION_QUANTUM_M),
                                  drawn[:, :2] / POSITION_QUANTUM_M)


def test_rerun_draws_the_car_and_its_lidar_at_the_car_pose(tmp_path: Path) -> None:
    pose = Pose2D(3.0, 0.4, 0.9)
    rec = RerunRecorder(tmp_path)
    rec.begin(_scene())
    rec.set_time(2.0, 2000)
    rec.log_truth(pose, 1.0, 0.0)
    rec.close()
    path = tmp_path / "recording.rrd"
    _, car_rows = _rrd_rows(path, "/map/car")
    car = _latest(car_rows, 2.0)
    footprint, _ = _rrd_rows(path, "/map/car/footprint")
    lidar, _ = _rrd_rows(path, "/map/car/lidar")

    def in_map(local: list[float]) -> np.ndarray:
        p = _quat_rotate(np.asarray(car["Transform3D:quaternion"]), np.asarray([local]))
        return (p + np.asarray(car["Transform3D:translation"]))[0, :2]

    car_len, overhang = F1TENTH.length, F1TENTH.rear_overhang
    want_centre = pose.transform_points(np.array([[0.5 * car_len - overhang, 0.0]]))[0]
    np.testing.assert_allclose(in_map(footprint["Boxes3D:centers"]), want_centre, atol=1e-6)
    want_lidar = pose.transform_points(np.array([[F1TENTH.lidar_x, 0.0]]))[0]
    np.testing.assert_allclose(in_map(lidar["Points3D:positions"]), want_lidar, atol=1e-6)


# --------------------------------------------------------------------- MCAP (ROS rules)


def _read_mcap(path: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    from sbamp_twin.ros.convert import ros2_typestore

    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=ros2_typestore()) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def test_mcap_grid_puts_an_occupied_cell_at_its_world_point(tmp_path: Path) -> None:
    point = np.array([[2.05, 0.75]])
    rec = McapRecorder(tmp_path)
    rec.begin(_scene())
    rec.set_time(0.5, 500)
    rec.log_grid(_grid_with(point))
    rec.close()
    (msg,) = _read_mcap(tmp_path / "run.mcap")["/occupancy_grid"]
    values, world = ros_grid_cells(msg)
    drawn = world[values == 100]
    assert len(drawn) == 1
    np.testing.assert_allclose(drawn[0], point[0], atol=1e-6)


@pytest.mark.parametrize("theta", [0.0, 0.7])
def test_mcap_scan_through_tf_lands_on_the_wall(tmp_path: Path, theta: float) -> None:
    from sbamp_twin.messages import Odometry, Twist2D

    base = Pose2D(1.3, -0.2, theta)
    laser = base.compose(Pose2D(F1TENTH.lidar_x, 0.0, 0.0))
    scan, hits = _wall_scan(laser, 0.95)
    rec = McapRecorder(tmp_path)
    rec.begin(_scene())
    rec.set_time(1.0, 1000)
    rec.log_odometry(Odometry(1.0, base, Twist2D()))
    rec.log_scan(scan, laser)
    rec.close()
    msgs = _read_mcap(tmp_path / "run.mcap")
    (tf,) = msgs["/tf"]
    (static,) = msgs["/tf_static"]
    (ros_scan,) = msgs["/scan"]
    chain = []
    for m in (tf, static):
        tr = m.transforms[0].transform
        chain.append(
            (np.array([tr.translation.x, tr.translation.y, tr.translation.z]),
             np.array([tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w]))
        )
    assert (tf.transforms[0].child_frame_id, static.transforms[0].child_frame_id) == (
        "base_link", ros_scan.header.frame_id)
    k = np.arange(len(ros_scan.ranges))
    a = ros_scan.angle_min + k * ros_scan.angle_increment
    p = np.column_stack((ros_scan.ranges * np.cos(a), ros_scan.ranges * np.sin(a), 0 * a))
    for t, q in reversed(chain):  # laser -> base_link -> map
        p = _quat_rotate(q, p) + t
    np.testing.assert_allclose(p[:, :2], hits, atol=1e-5)
