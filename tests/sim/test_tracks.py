"""The built-in tracks, the track registry and the wall rasterizer."""

from __future__ import annotations

import math
import runpy
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sbamp_twin.errors import TrackError
from sbamp_twin.messages import Obstacle, Pose2D
from sbamp_twin.params import F1TENTH
from sbamp_twin.sim.tracks import (
    TRACKS,
    Track,
    distance_to_walls,
    list_tracks,
    load_track,
    rasterize,
    tracks_dir,
    walls_from_xml,
)

LIDAR_Z = F1TENTH.lidar_z
WALLS_ONLY = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)


def cast(model: mujoco.MjModel, data: mujoco.MjData, origin, angles) -> np.ndarray:
    """Planar mj_multiRay from ``origin`` (x, y) at lidar height, seeing group 0 only."""
    angles = np.asarray(angles, dtype=np.float64)
    n = angles.size
    vec = np.column_stack((np.cos(angles), np.sin(angles), np.zeros(n))).ravel()
    geomid = np.zeros(n, dtype=np.int32)
    dist = np.zeros(n, dtype=np.float64)
    pnt = np.array([origin[0], origin[1], LIDAR_Z], dtype=np.float64)
    mujoco.mj_multiRay(model, data, pnt, vec, WALLS_ONLY, 1, -1, geomid, dist, None, n, 100.0)
    return dist


def compiled(track: Track) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_path(str(track.xml_path))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def left_normals(track: Track) -> np.ndarray:
    h = track.centerline.headings()
    return np.column_stack((-np.sin(h), np.cos(h)))


# -- registry ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(TRACKS))
def test_every_registered_track_loads_and_steps_in_mujoco(name):
    track = TRACKS[name]()
    model, data = compiled(track)
    mujoco.mj_step(model, data, nstep=10)
    floor = model.geom("floor")
    assert floor.group[0] == 1
    assert len(track.walls) >= 4 and model.ngeom <= 16  # few geoms: ray cost grows with them
    for wall in track.walls:
        g = model.geom(wall.name)
        assert (g.group[0], g.contype[0], g.conaffinity[0]) == (0, 1, 3)
        half_height = g.size[2] if wall.shape == "box" else g.size[1]
        assert 0.25 <= 2 * half_height <= 0.4  # walls ~0.3 m tall, above the lidar plane
    # The car's geoms (contype 2, conaffinity 1) must collide with every world geom.
    car_type, car_aff = 2, 1
    for g in range(model.ngeom):
        assert (model.geom_contype[g] & car_aff) or (car_type & model.geom_conaffinity[g])


def test_committed_track_files_match_their_generator():
    generator = runpy.run_path(str(tracks_dir() / "generate.py"))
    for name, text in generator["render_all"]().items():
        assert (tracks_dir() / name).read_text() == text, f"{name}: rerun generate.py"


def test_list_tracks_names_the_three_builtins():
    assert {"corridor_5x2", "straightaway", "indoor_loop"} <= set(list_tracks())


def test_unknown_track_name_raises_track_error_listing_known_names():
    with pytest.raises(TrackError, match=r"corridor_5x2.*straightaway"):
        load_track("no_such_track")


def test_track_xml_without_centerline_raises_track_error(tmp_path):
    xml = tmp_path / "bare.xml"
    shutil.copy(tracks_dir() / "corridor_5x2.xml", xml)
    with pytest.raises(TrackError, match="no centerline"):
        load_track(xml)
    track = load_track(xml, centerline=tracks_dir() / "corridor_5x2.csv")
    assert track.name == "bare" and len(track.centerline) == 41


def test_missing_track_xml_raises_track_error(tmp_path):
    with pytest.raises(TrackError, match="not found"):
        load_track(tmp_path / "nope.xml")


def test_models_dir_env_var_adds_user_tracks_to_the_registry(tmp_path, monkeypatch):
    (tmp_path / "tracks").mkdir()
    for suffix in (".xml", ".csv"):
        shutil.copy(tracks_dir() / f"corridor_5x2{suffix}", tmp_path / "tracks" / f"mine{suffix}")
    monkeypatch.setenv("SBAMP_TWIN_MODELS", str(tmp_path))
    assert "mine" in list_tracks()
    assert load_track("mine").xml_path == (tmp_path / "tracks" / "mine.xml").resolve()


def test_default_start_is_the_first_centerline_point_facing_along_it():
    track = load_track("indoor_loop")
    p0, p1 = track.centerline.points[:2]
    assert track.default_start.xy == pytest.approx(p0)
    assert track.default_start.theta == pytest.approx(math.atan2(*(p1 - p0)[::-1]))


def test_bounds_enclose_every_wall_with_a_small_margin():
    for name in TRACKS:
        track = load_track(name)
        xmin, ymin, xmax, ymax = track.bounds
        model, _ = compiled(track)
        for w in track.walls:
            aabb = model.geom(w.name)
            lo = aabb.pos[:2] - aabb.size[:2]
            hi = aabb.pos[:2] + aabb.size[:2]
            assert xmin < lo[0] and ymin < lo[1] and hi[0] < xmax and hi[1] < ymax
        assert xmin > -3 and xmax < 43  # margin is small, not the floor's


# -- geometry of the built-in tracks ----------------------------------------------------
def test_corridor_inner_size_is_5_by_2_m_within_1_cm():
    track = load_track("corridor_5x2")
    model, data = compiled(track)
    for x, y in [(2.5, 0.0), (0.7, -0.6), (4.4, 0.8)]:
        compass = [0.0, math.pi / 2, math.pi, -math.pi / 2]
        east, north, west, south = cast(model, data, (x, y), compass)
        assert east + west == pytest.approx(5.0, abs=0.01)
        assert north + south == pytest.approx(2.0, abs=0.01)
        assert west == pytest.approx(x, abs=0.01) and south == pytest.approx(y + 1.0, abs=0.01)
    line = track.centerline
    assert not line.closed
    assert line.points[0] == pytest.approx([0.5, 0.0])
    assert line.points[-1] == pytest.approx([4.5, 0.0])
    assert np.all(line.points[:, 1] == 0.0)


def test_corridor_car_rotated_90_deg_faces_a_wall_1_m_away():
    model, data = compiled(load_track("corridor_5x2"))
    ahead = cast(model, data, (2.5, 0.0), [math.pi / 2])[0]
    assert ahead == pytest.approx(1.0, abs=0.01)


def test_straightaway_leaves_0_4_m_after_a_2_75_m_lateral_displacement():
    track = load_track("straightaway")
    line = track.centerline
    assert line.length >= 30.0
    normals = left_normals(track)
    for side in (+1.0, -1.0):
        displaced = line.points + side * 2.75 * normals
        clearance = distance_to_walls(displaced, track.walls) - F1TENTH.half_width
        assert clearance.min() >= 0.4
    # The same margin seen by rays in the compiled world (not only the parsed walls).
    model, data = compiled(track)
    for x in (0.0, 20.0, 40.0):
        for side in (+1.0, -1.0):
            d = cast(model, data, (x, side * 2.75), [side * math.pi / 2])[0]
            assert d - F1TENTH.half_width >= 0.4


@pytest.mark.parametrize("name", ["corridor_5x2", "straightaway", "indoor_loop"])
def test_centerline_runs_in_free_space_with_margin(name):
    track = load_track(name)
    d = distance_to_walls(track.centerline.points, track.walls)
    assert d.min() >= 0.45 - 1e-9  # car half width 0.155 m plus >= 0.29 m
    # Between points too: sample each segment.
    pts = track.centerline.points
    nxt = np.roll(pts, -1, axis=0) if track.centerline.closed else pts[1:]
    mids = 0.5 * (pts[: len(nxt)] + nxt)
    assert distance_to_walls(mids, track.walls).min() >= 0.45 - 1e-9


@pytest.mark.parametrize("name", ["corridor_5x2", "straightaway", "indoor_loop"])
def test_centerline_widths_reach_the_walls(name):
    track = load_track(name)
    line = track.centerline
    n = left_normals(track)
    left_ends = line.points + line.w_left[:, None] * n
    right_ends = line.points - line.w_right[:, None] * n
    # Each width ends on a wall, and no wall is nearer than the nearer width.
    assert distance_to_walls(left_ends, track.walls).max() < 2e-3
    assert distance_to_walls(right_ends, track.walls).max() < 2e-3
    nearest = distance_to_walls(line.points, track.walls)
    assert np.all(nearest <= np.minimum(line.w_left, line.w_right) + 1e-6)


def _turns(track: Track, window_m: float = 3.0) -> list[float]:
    """Arc lengths where the heading turns by >= 80 deg within ``window_m`` (one per turn)."""
    line = track.centerline
    h = np.unwrap(line.headings())
    s = line.arc_length
    found: list[float] = []
    for i in range(len(line)):
        j = np.searchsorted(s, s[i] + window_m)
        if j < len(line) and abs(h[j] - h[i]) >= math.radians(80):
            if not found or s[i] - found[-1] > window_m:
                found.append(float(s[i]))
    return found


def test_indoor_loop_is_a_ccw_loop_with_at_least_two_tight_90_deg_turns():
    track = load_track("indoor_loop")
    line = track.centerline
    assert line.closed
    x, y = line.points.T
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # CCW: left is inside
    assert len(_turns(track)) >= 2
    # The turns are tight: a full 90 deg within 2 m of arc (radius ~1 m, near the car's
    # 0.74 m minimum), around sharp inner corners.
    assert len(_turns(track, window_m=2.0)) >= 2
    # Long straightaways: some run of >= 15 m with constant heading.
    straight = np.abs(np.diff(np.unwrap(line.headings()))) < 1e-6
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate(([0], straight, [0])))))[::2]
    assert runs.max() * 0.1 >= 15.0
    hall = line.w_left + line.w_right
    assert 1.6 <= np.median(hall) <= 2.5


def test_indoor_loop_has_a_cluttered_corridor_with_1_m_gaps():
    track = load_track("indoor_loop")
    clutter = [w for w in track.walls if w.name.startswith("clutter_")]
    assert len(clutter) >= 3
    assert {w.shape for w in clutter} == {"box", "cylinder"}
    line = track.centerline
    assert distance_to_walls(line.points, clutter).min() >= 0.35
    model, data = compiled(track)
    n = left_normals(track)
    for box in clutter:
        # The centerline points beside this box: the hallway there must keep >= 1.0 m.
        beside = np.flatnonzero(np.linalg.norm(line.points - box.pose.xy, axis=1) < 1.3)
        assert beside.size > 0, box.name
        for i in beside:
            ang = math.atan2(n[i, 1], n[i, 0])
            left, right = cast(model, data, line.points[i], [ang, ang + math.pi])
            assert left + right >= 1.0, (box.name, i)


# -- walls from XML ---------------------------------------------------------------------
def test_walls_from_xml_reads_rotated_boxes_and_cylinders_and_skips_other_geoms(tmp_path):
    xml = tmp_path / "w.xml"
    xml.write_text("""<mujoco><compiler angle="radian"/><worldbody>
      <geom name="floor" type="plane" size="5 5 0.1" group="1"/>
      <geom name="wall_a" type="box" pos="1 2 0.15" size="0.5 0.05 0.15" euler="0 0 0.5"/>
      <geom name="clutter_c" type="cylinder" pos="-1 0 0.15" size="0.2 0.15"/>
      <geom name="deco" type="box" pos="0 0 0.1" size="0.1 0.1 0.1" group="2"/>
      <body pos="3 3 0"><geom name="movable" type="box" size="0.1 0.1 0.1"/></body>
    </worldbody></mujoco>""")
    walls = {w.name: w for w in walls_from_xml(xml)}
    assert set(walls) == {"wall_a", "clutter_c"}
    a, c = walls["wall_a"], walls["clutter_c"]
    assert (a.shape, a.pose.x, a.pose.y) == ("box", 1.0, 2.0)
    assert a.pose.theta == pytest.approx(0.5) and a.half_extents == pytest.approx((0.5, 0.05))
    assert c.shape == "cylinder" and c.half_extents == pytest.approx((0.2, 0.2))


def test_broken_track_xml_raises_track_error(tmp_path):
    xml = tmp_path / "bad.xml"
    xml.write_text("<mujoco><worldbody><geom type='box'/></worldbody>")
    with pytest.raises(TrackError, match=r"bad\.xml"):
        walls_from_xml(xml)


# -- rasterize --------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["corridor_5x2", "indoor_loop"])
def test_rasterize_marks_the_walls_within_one_cell(name):
    track = load_track(name)
    grid = rasterize(track, resolution=0.05)
    assert grid.origin.xy == pytest.approx(track.bounds[:2])
    occ = np.argwhere(grid.data == 100)
    free = np.argwhere(grid.data == 0)
    half_diag = 0.05 * math.sqrt(0.5)
    # Every occupied cell overlaps a wall; every cell whose centre is in a wall is occupied.
    assert distance_to_walls(grid.cell_to_world(occ), track.walls).max() <= half_diag + 1e-9
    assert distance_to_walls(grid.cell_to_world(free), track.walls).min() > 0.0
    # Cells touching a wall face only along their edge stay free: corridor rows are exact.
    if name == "corridor_5x2":
        row, col = grid.world_to_cell(np.array([[2.5, 0.0]]))[0]
        column = grid.data[:, col]
        below = np.flatnonzero(column[:row] == 100).max()
        above = row + np.flatnonzero(column[row:] == 100).min()
        assert (above - below - 1) * 0.05 == pytest.approx(2.0)


def test_rasterize_handles_rotated_boxes_cylinders_and_thin_walls():
    rng = np.random.default_rng(7)
    walls = [Obstacle("thin", "box", Pose2D(0.0, 0.0, 0.3), (2.0, 0.004))]
    for i in range(6):
        pose = Pose2D(*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi))
        walls.append(Obstacle(f"b{i}", "box", pose, tuple(rng.uniform(0.05, 0.6, 2))))
        walls.append(Obstacle(f"c{i}", "cylinder", Pose2D(*rng.uniform(-3, 3, 2), 0.0),
                              (float(rng.uniform(0.05, 0.5)),) * 2))
    res = 0.1
    grid = rasterize(walls, resolution=res, bounds=(-4.0, -4.0, 4.0, 4.0))
    # Cells whose square meets a shape are occupied, others free (checked by sampling).
    inside_pts = rng.uniform(-3.9, 3.9, (20000, 2))
    inside_pts = inside_pts[distance_to_walls(inside_pts, walls) == 0.0]
    rc = grid.world_to_cell(inside_pts)
    assert np.all(grid.data[rc[:, 0], rc[:, 1]] == 100)
    occ = np.argwhere(grid.data == 100)
    assert distance_to_walls(grid.cell_to_world(occ), walls).max() <= res * math.sqrt(0.5) + 1e-9
    # The 8 mm wall leaves no gap in its row of cells along its length.
    along = np.linspace(-1.9, 1.9, 200)
    pts = np.column_stack((along * math.cos(0.3), along * math.sin(0.3)))
    rc = grid.world_to_cell(pts)
    assert np.all(grid.data[rc[:, 0], rc[:, 1]] == 100)


def test_rasterize_rejects_a_non_positive_resolution():
    with pytest.raises(TrackError, match="resolution"):
        rasterize(load_track("corridor_5x2"), resolution=0.0)


def test_track_files_live_next_to_the_package():
    assert tracks_dir() == Path(__file__).resolve().parents[2] / "models" / "tracks"


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(TRACKS))
def test_every_registered_track_hosts_the_car_at_its_default_start(name):
    world_mod = pytest.importorskip("sbamp_twin.sim.world")
    lidar_mod = pytest.importorskip("sbamp_twin.sensors.lidar")
    track = load_track(name)
    world = world_mod.World(track.xml_path, start=track.default_start)
    world.step(200)
    assert not world.in_collision() and world.collision_count == 0
    assert world.pose().xy == pytest.approx(track.default_start.xy, abs=0.02)
    scan = lidar_mod.Lidar(world, lidar_mod.LidarConfig(noise_std=0.0)).scan(world.time)
    hits = scan.ranges[scan.valid_mask()]
    assert hits.size > 0.5 * scan.num_beams
    # Nothing nearer than the wall clearance of the laser's own position.
    laser = world.laser_pose()
    assert hits.min() >= distance_to_walls(laser.xy[None], track.walls)[0] - 0.01


def test_missing_models_dir_names_the_env_var(tmp_path, monkeypatch):
    monkeypatch.setenv("SBAMP_TWIN_MODELS", str(tmp_path))
    with pytest.raises(TrackError, match="SBAMP_TWIN_MODELS"):
        load_track("corridor_5x2")


def test_a_world_slow_to_set_up_is_said_once_per_process_with_its_size(
        tmp_path, monkeypatch, caplog):
    from sbamp_twin.sim import map_import, tracks

    for ext in ("xml", "csv"):
        shutil.copy(tracks.tracks_dir() / f"straightaway.{ext}", tmp_path / f"big.{ext}")
    monkeypatch.setattr(tracks, "_warned_slow", set())
    monkeypatch.setattr(map_import, "SLOW_SETUP_S", -1.0)  # every world counts as slow
    with caplog.at_level("WARNING", logger="sbamp_twin.sim.tracks"):
        for _ in range(3):  # a sweep or a benchmark builds many worlds from one file
            tracks.load_track(str(tmp_path / "big.xml"))
    said = [r.getMessage() for r in caplog.records if "to set up" in r.getMessage()]
    assert len(said) == 1, said
    assert said[0].startswith("big.xml: ") and "wall geoms" in said[0]
    monkeypatch.setattr(map_import, "SLOW_SETUP_S", 5.0)
    # The estimate itself: a 4,000-box map of 75 m x 75 m (benchmarks/race_map.py) sets
    # up in about a second, so it says nothing; 50,000 boxes take longer to compile alone.
    assert map_import.setup_estimate_s(4_000, 75.0 * 75.0) < 2.0
    assert map_import.setup_estimate_s(50_000, 0.0) > 5.0


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_a_centerline_without_widths_gets_them_from_the_walls(tmp_path: Path,
                                                              direction: float) -> None:
    # a line 0.3 m left of the 2 m corridor's axis (walls' inner faces at y = +-1)
    xs = np.arange(0.5, 4.51, 0.1)[::int(direction)]
    csv = tmp_path / "line.csv"
    csv.write_text("x,y\n" + "".join(f"{x:.2f},0.3\n" for x in xs))
    line = load_track(tracks_dir() / "corridor_5x2.xml", centerline=csv).centerline
    north, south = (line.w_left, line.w_right) if direction > 0 else (line.w_right, line.w_left)
    np.testing.assert_allclose(north, 0.7, atol=0.05)
    np.testing.assert_allclose(south, 1.3, atol=0.05)
    # widths the file gives are kept as written
    csv.write_text("x,y,w_tr_right_m,w_tr_left_m\n" + "".join(f"{x:.2f},0.3,0.4,0.5\n"
                                                             for x in xs))
    line = load_track(tracks_dir() / "corridor_5x2.xml", centerline=csv).centerline
    assert np.all(line.w_right == 0.4) and np.all(line.w_left == 0.5)
