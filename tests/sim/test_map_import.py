"""Importing ROS map_server maps (yaml + pgm/png) into MuJoCo track worlds."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from PIL import Image

from sbamp_twin.errors import MapImportError, TrackError
from sbamp_twin.sim.map_import import (
    drop_specks,
    import_map,
    merge_rectangles,
    read_map,
)
from sbamp_twin.sim.tracks import load_track, rasterize, walls_from_xml

BLACK, WHITE, GREY = 0, 254, 205  # map_saver's occupied / free / unknown shades


def write_pgm(path: Path, img: np.ndarray, *, plain: bool = False) -> Path:
    """Write a grey image (row 0 = top) as a P5 (binary) or P2 (plain) PGM with a comment."""
    h, w = img.shape
    header = f"{'P2' if plain else 'P5'}\n# CREATOR: test\n{w} {h}\n255\n".encode()
    if plain:
        body = "\n".join(" ".join(str(int(v)) for v in row) for row in img).encode() + b"\n"
    else:
        body = img.astype(np.uint8).tobytes()
    path.write_bytes(header + body)
    return path


def write_yaml(path: Path, image: str, *, resolution=0.05, origin=(0.0, 0.0, 0.0), negate=0,
               occupied_thresh=0.65, free_thresh=0.196, mode: str | None = None) -> Path:
    lines = [f"image: {image}", f"resolution: {resolution}",
             f"origin: [{origin[0]}, {origin[1]}, {origin[2]}]", f"negate: {negate}",
             f"occupied_thresh: {occupied_thresh}", f"free_thresh: {free_thresh}"]
    if mode is not None:
        lines.append(f"mode: {mode}")
    path.write_text("\n".join(lines) + "\n")
    return path


def make_map(tmp_path: Path, img: np.ndarray, **yaml_fields) -> Path:
    write_pgm(tmp_path / "map.pgm", img)
    return write_yaml(tmp_path / "map.yaml", "map.pgm", **yaml_fields)


def room_image(h: int = 60, w: int = 80) -> np.ndarray:
    """A walled room with a pillar and some unknown outside, as map_saver writes it."""
    img = np.full((h, w), WHITE, dtype=np.uint8)
    img[:, :3] = GREY
    img[2:-2, 3] = BLACK
    img[2:-2, -4:-2] = BLACK
    img[2:4, 3:-2] = BLACK
    img[-4:-2, 3:-2] = BLACK
    img[20:26, 40:47] = BLACK  # pillar
    img[-2:, :] = GREY
    return img


# -- map_server conventions -------------------------------------------------------------
def test_trinary_thresholds_and_row_order_follow_map_server(tmp_path):
    img = np.array([[0, 254, 205, 60],
                    [254, 254, 254, 254],
                    [100, 254, 254, 210]], dtype=np.uint8)
    m = read_map(make_map(tmp_path, img))
    # Image row 0 is the top of the map: it becomes the last grid row (max y).
    assert m.occupancy.shape == (3, 4)
    top = m.occupancy[2]
    # p = (255 - v) / 255: 0 -> 1.0 occupied; 254 -> 0.004 free; 205 -> 0.196 is not
    # below free_thresh 0.196 (strict) -> unknown; 60 -> 0.765 occupied.
    assert top.tolist() == [100, 0, -1, 100]
    # 100 -> 0.608: between the thresholds -> unknown; 210 -> 0.176 -> free.
    assert m.occupancy[0].tolist() == [-1, 0, 0, 0]
    assert m.occupancy.dtype == np.int8


def test_negate_makes_white_occupied(tmp_path):
    img = np.array([[0, 255, 128]], dtype=np.uint8)
    m = read_map(make_map(tmp_path, img, negate=1))
    assert m.occupancy.tolist() == [[0, 100, -1]]


def test_thresholds_from_the_yaml_are_used(tmp_path):
    img = np.array([[100, 150]], dtype=np.uint8)  # p = 0.608, 0.412
    m = read_map(make_map(tmp_path, img, occupied_thresh=0.5, free_thresh=0.45))
    assert m.occupancy.tolist() == [[100, 0]]


def test_plain_p2_pgm_reads_like_binary_p5(tmp_path):
    img = room_image(12, 9)
    write_pgm(tmp_path / "a.pgm", img)
    write_pgm(tmp_path / "b.pgm", img, plain=True)
    a = read_map(write_yaml(tmp_path / "a.yaml", "a.pgm"))
    b = read_map(write_yaml(tmp_path / "b.yaml", "b.pgm"))
    assert np.array_equal(a.occupancy, b.occupancy)
    assert (a.occupancy == 100).any() and (a.occupancy == -1).any()


def test_png_grey_rgb_and_alpha_follow_map_server(tmp_path):
    grey = room_image(10, 12)
    Image.fromarray(grey, mode="L").save(tmp_path / "g.png")
    Image.fromarray(np.repeat(grey[..., None], 3, axis=2), mode="RGB").save(tmp_path / "c.png")
    ref = read_map(make_map(tmp_path, grey)).occupancy
    for name in ("g", "c"):
        m = read_map(write_yaml(tmp_path / f"{name}.yaml", f"{name}.png"))
        assert np.array_equal(m.occupancy, ref), name
    # Trinary mode averages the opacity in: a transparent black pixel has shade 0.25,
    # p = 0.75 -> still occupied; a transparent white one has shade 0.75 -> p 0.25 unknown.
    rgba = np.array([[[0, 0, 0, 0], [255, 255, 255, 0], [255, 255, 255, 255]]], dtype=np.uint8)
    Image.fromarray(rgba, mode="RGBA").save(tmp_path / "a.png")
    m = read_map(write_yaml(tmp_path / "a.yaml", "a.png"))
    assert m.occupancy.tolist() == [[100, -1, 0]]
    # Scale mode: any translucent pixel is unknown.
    m = read_map(write_yaml(tmp_path / "s.yaml", "a.png", mode="scale"))
    assert m.occupancy.tolist() == [[-1, -1, 0]]


def test_scale_and_raw_modes(tmp_path):
    img = np.array([[0, 255, 153]], dtype=np.uint8)  # p(153) = 0.4
    m = read_map(make_map(tmp_path, img, mode="scale", occupied_thresh=0.6, free_thresh=0.2))
    assert m.occupancy.tolist() == [[100, 0, 50]]
    img = np.array([[0, 50, 100, 101, 255]], dtype=np.uint8)
    m = read_map(make_map(tmp_path, img, mode="raw"))
    assert m.occupancy.tolist() == [[0, 50, 100, -1, -1]]


# -- errors -----------------------------------------------------------------------------
def test_missing_yaml_or_image_raises_map_import_error_naming_the_file(tmp_path):
    with pytest.raises(MapImportError, match=r"nope\.yaml"):
        read_map(tmp_path / "nope.yaml")
    y = write_yaml(tmp_path / "m.yaml", "missing.pgm")
    with pytest.raises(MapImportError, match=r"'image'.*missing\.pgm"):
        read_map(y)


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"resolution": -0.05}, "resolution"),
        ({"origin": (0.0, 0.0, "x")}, "origin"),
        ({"occupied_thresh": 0.1, "free_thresh": 0.5}, "free_thresh"),
        ({"negate": 3}, "negate"),
        ({"mode": "fancy"}, "mode"),
    ],
)
def test_bad_yaml_fields_raise_map_import_error_naming_the_field(tmp_path, fields, named):
    y = make_map(tmp_path, room_image(5, 5), **fields)
    with pytest.raises(MapImportError, match=f"map.yaml.*'{named}'"):
        read_map(y)


def test_missing_required_field_and_bad_yaml_raise(tmp_path):
    write_pgm(tmp_path / "m.pgm", room_image(5, 5))
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
                                     "negate: 0\nfree_thresh: 0.2\n")
    with pytest.raises(MapImportError, match="missing field 'occupied_thresh'"):
        read_map(tmp_path / "m.yaml")
    (tmp_path / "m.yaml").write_text("image: [unclosed\n")
    with pytest.raises(MapImportError, match="not valid YAML"):
        read_map(tmp_path / "m.yaml")
    # a mis-indented map (PyYAML's own message spans three lines): one line, with where
    (tmp_path / "m.yaml").write_text("image: m.pgm\n resolution: 0.05\n")
    with pytest.raises(MapImportError) as err:
        read_map(tmp_path / "m.yaml")
    assert "\n" not in str(err.value) and "at line 2, column 12" in str(err.value)


def test_numbers_are_read_as_map_server_reads_them(tmp_path):
    """map_server's yaml-cpp reads any scalar that spells a number: ``5e-2`` (a string to
    PyYAML's YAML 1.1, no dot), quoted numbers, a quoted negate."""
    ref = read_map(make_map(tmp_path, room_image(6, 5))).occupancy
    (tmp_path / "map.yaml").write_text(
        "image: map.pgm\nresolution: 5e-2\norigin: ['-1.5', 2e0, 0]\nnegate: '0'\n"
        "occupied_thresh: '0.65'\nfree_thresh: 1.96e-1\n")
    m = read_map(tmp_path / "map.yaml")
    assert m.resolution == 0.05 and (m.origin.x, m.origin.y) == (-1.5, 2.0)
    assert not m.negate and m.free_thresh == 0.196 and m.occupied_thresh == 0.65
    np.testing.assert_array_equal(m.occupancy, ref)
    (tmp_path / "map.yaml").write_text(
        "image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: '1'\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    assert read_map(tmp_path / "map.yaml").negate
    for bad in ("resolution: '5 cm'", "resolution: .inf", "resolution: true"):
        (tmp_path / "map.yaml").write_text(
            f"image: map.pgm\n{bad}\norigin: [0, 0, 0]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
        with pytest.raises(MapImportError, match="'resolution' must be a finite number"):
            read_map(tmp_path / "map.yaml")


def test_unsupported_image_raises_map_import_error(tmp_path):
    (tmp_path / "m.png").write_bytes(b"this is not an image")
    with pytest.raises(MapImportError, match=r"m\.png.*unsupported"):
        read_map(write_yaml(tmp_path / "m.yaml", "m.png"))
    (tmp_path / "t.pgm").write_bytes(b"P5\n4 4\n255\n\x00")
    with pytest.raises(MapImportError, match="shorter"):
        read_map(write_yaml(tmp_path / "t.yaml", "t.pgm"))


# -- merging ----------------------------------------------------------------------------
def _paint(rects, shape) -> np.ndarray:
    cover = np.zeros(shape, dtype=np.int32)
    for r0, c0, r1, c1 in rects:
        assert 0 <= r0 < r1 <= shape[0] and 0 <= c0 < c1 <= shape[1]
        cover[r0:r1, c0:c1] += 1
    return cover


@settings(max_examples=150, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 14), st.integers(1, 14))))
def test_merged_rectangles_cover_exactly_the_occupied_cells(mask):
    disjoint = merge_rectangles(mask, overlap=False)
    assert np.array_equal(_paint(disjoint, mask.shape), mask.astype(np.int32))  # each cell once
    rects = merge_rectangles(mask)
    cover = _paint(rects, mask.shape)
    assert np.array_equal(cover > 0, mask)  # union is exactly the occupied cells
    assert len(rects) <= len(disjoint) <= mask.sum()
    # None is redundant: each covers some cell no other rectangle covers.
    for r0, c0, r1, c1 in rects:
        assert (cover[r0:r1, c0:c1] == 1).any()


def test_simple_shapes_merge_into_few_rectangles():
    mask = np.zeros((30, 40), dtype=bool)
    assert merge_rectangles(mask) == []
    mask[5:20, 7:33] = True
    assert merge_rectangles(mask) == [(5, 7, 20, 33)]
    room = np.zeros((50, 60), dtype=bool)
    room[0:2, :] = room[-2:, :] = room[:, 0:3] = room[:, -3:] = True
    assert len(merge_rectangles(room)) == 4
    crossing = np.zeros((40, 50), dtype=bool)  # walls that run past each other's ends
    crossing[2:4, :] = crossing[-4:-2, :] = crossing[:, 2:4] = crossing[:, -4:-2] = True
    assert len(merge_rectangles(crossing)) == 4
    assert len(merge_rectangles(crossing, overlap=False)) == 8
    ell = np.zeros((10, 10), dtype=bool)
    ell[:, :2] = True
    ell[-2:, :] = True
    assert len(merge_rectangles(ell)) == 2


def test_merging_a_large_maze_map_gives_few_boxes():
    rng = np.random.default_rng(3)
    mask = np.zeros((1200, 1200), dtype=bool)
    for _ in range(40):  # axis-aligned wall segments 3 cells thick
        r, c = rng.integers(0, 1150, 2)
        length = int(rng.integers(50, 600))
        if rng.random() < 0.5:
            mask[r:r + 3, c:c + length] = True
        else:
            mask[r:r + length, c:c + 3] = True
    rects = merge_rectangles(mask)
    assert np.array_equal(_paint(rects, mask.shape) > 0, mask)
    assert len(rects) < 200  # vs ~100k occupied cells


def test_drop_specks_removes_isolated_cells_but_keeps_walls():
    mask = np.zeros((20, 20), dtype=bool)
    mask[2, 2] = mask[10, 15] = True  # specks
    mask[5, 5:15] = True  # a wall
    mask[15:17, 3:5] = True  # a 4-cell blob
    kept = drop_specks(mask, min_cells=4)
    assert not kept[2, 2] and not kept[10, 15]
    assert kept[5, 5:15].all() and kept[15:17, 3:5].all()
    assert drop_specks(mask, 1) is mask


# -- worlds -----------------------------------------------------------------------------
def test_imported_world_follows_the_track_contract_and_reports_counts(tmp_path):
    img = room_image()
    report = import_map(make_map(tmp_path, img, resolution=0.05, origin=(-1.0, -0.5, 0.0)),
                        tmp_path / "room.xml")
    occupied = int((img == BLACK).sum())
    assert report.occupied_cells == occupied and report.dropped_cells == 0
    assert report.rectangles <= 6  # 4 walls + pillar, not one geom per pixel
    assert (report.width, report.height) == (80, 60)
    model = mujoco.MjModel.from_xml_path(str(report.out_xml))
    boxes = [g for g in range(model.ngeom) if model.geom_group[g] == 0]
    assert len(boxes) == report.rectangles
    assert all(model.geom_contype[g] == 1 and model.geom_conaffinity[g] == 3 for g in boxes)
    assert model.geom("floor").group[0] == 1
    # The walls start 3 cells in from the image's left edge and 2 cells up from its bottom.
    xmin, ymin, xmax, ymax = report.bounds
    assert xmin == pytest.approx(-1.0 + 3 * 0.05) and ymin == pytest.approx(-0.5 + 2 * 0.05)
    assert xmax == pytest.approx(-1.0 + 78 * 0.05) and ymax == pytest.approx(-0.5 + 58 * 0.05)
    assert str(report.rectangles) in report.summary()


def test_imported_walls_rasterize_back_to_the_map(tmp_path):
    res, origin = 0.1, (-2.35, 4.0, 0.0)
    yaml_path = make_map(tmp_path, room_image(), resolution=res, origin=origin)
    m = read_map(yaml_path)
    report = import_map(yaml_path, tmp_path / "room.xml")
    walls = walls_from_xml(report.out_xml)
    bounds = (origin[0], origin[1], origin[0] + m.width * res, origin[1] + m.height * res)
    grid = rasterize(walls, resolution=res, bounds=bounds)
    assert np.array_equal(grid.data == 100, m.occupied_mask())


def test_single_pixel_lands_where_the_origin_and_row_order_put_it(tmp_path):
    img = np.full((4, 6), WHITE, dtype=np.uint8)
    img[0, 3] = BLACK  # top row, 4th column
    report = import_map(make_map(tmp_path, img, resolution=0.1, origin=(-1.5, 2.0, 0.0)),
                        tmp_path / "px.xml", wall_height=0.4)
    model = mujoco.MjModel.from_xml_path(str(report.out_xml))
    g = model.geom("wall_00000")
    assert g.pos == pytest.approx([-1.5 + 0.35, 2.0 + 0.35, 0.2])
    assert g.size == pytest.approx([0.05, 0.05, 0.2])


def test_origin_yaw_rotates_the_map_about_its_lower_left_corner(tmp_path):
    img = np.full((4, 6), WHITE, dtype=np.uint8)
    img[-1, 5] = BLACK  # bottom row, last column: local centre (0.55, 0.05)
    report = import_map(make_map(tmp_path, img, resolution=0.1, origin=(1.0, 1.0, math.pi / 2)),
                        tmp_path / "rot.xml")
    (wall,) = walls_from_xml(report.out_xml)
    assert wall.pose.xy == pytest.approx([1.0 - 0.05, 1.0 + 0.55])
    assert wall.pose.theta == pytest.approx(math.pi / 2)


def test_load_track_imports_a_yaml_map_into_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SBAMP_TWIN_CACHE", str(tmp_path / "cache"))
    yaml_path = make_map(tmp_path, room_image(), resolution=0.05)
    with pytest.raises(TrackError, match="centerline"):
        load_track(yaml_path)
    csv = tmp_path / "line.csv"
    csv.write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n1.0,1.5,0.5,0.5\n3.0,1.5,0.5,0.5\n")
    track = load_track(yaml_path, centerline=csv)
    assert track.map_yaml == yaml_path.resolve()
    assert track.xml_path.parent == (tmp_path / "cache").resolve()
    assert len(track.walls) == import_map(yaml_path, tmp_path / "again.xml").rectangles
    again = load_track(yaml_path, centerline=csv)  # cached: same file, not rewritten
    assert again.xml_path == track.xml_path


# -- lidar against the map ------------------------------------------------------------
def grid_ray_distance(mask: np.ndarray, origin: tuple[float, float], res: float,
                      p: np.ndarray, direction: np.ndarray, max_range: float) -> float:
    """Distance from p along a unit direction to the first occupied cell of ``mask``
    (row 0 = min y), by exact grid traversal (Amanatides-Woo); inf if none within range."""
    g = (p - np.asarray(origin)) / res
    cell = np.floor(g).astype(int)
    step = np.where(direction > 0, 1, -1)
    with np.errstate(divide="ignore"):
        t_delta = np.where(direction != 0, res / np.abs(direction), np.inf)
        next_edge = cell + (step > 0)
        t_max = np.where(direction != 0, (next_edge - g) * res / direction, np.inf)
    t = 0.0
    h, w = mask.shape
    while t <= max_range:
        col, row = cell
        if 0 <= row < h and 0 <= col < w and mask[row, col]:
            return t
        axis = int(np.argmin(t_max))
        t = float(t_max[axis])
        cell[axis] += step[axis]
        t_max[axis] += t_delta[axis]
    return math.inf


def lidar_test_map(tmp_path: Path) -> Path:
    """A room with a pillar, a staircase-diagonal wall and specks, at 0.05 m."""
    img = room_image(90, 120)
    for i in range(25):
        img[60 - i: 62 - i, 70 + i: 72 + i] = BLACK  # 45 deg staircase
    img[70, 30] = img[15, 100] = BLACK  # single-cell specks
    return make_map(tmp_path, img, resolution=0.05, origin=(-0.8, -1.3, 0.0))


def assert_scan_matches_grid(ranges, angles, laser_xy, laser_yaw, m, max_range) -> None:
    mask = m.occupied_mask()
    origin = (m.origin.x, m.origin.y)
    res = m.resolution
    occupied_xy = m.to_grid().cell_to_world(np.argwhere(mask))
    hits = 0
    for r, a in zip(ranges, angles, strict=True):
        d = np.array([math.cos(laser_yaw + a), math.sin(laser_yaw + a)])
        expected = grid_ray_distance(mask, origin, res, np.asarray(laser_xy), d, max_range)
        if math.isinf(expected):
            assert math.isinf(r) and r > 0
            continue
        hits += 1
        assert abs(r - expected) <= res, (a, r, expected)  # within one cell
        end = np.asarray(laser_xy) + r * d
        assert np.min(np.linalg.norm(occupied_xy - end, axis=1)) <= res * 1.5
    assert hits > 0.9 * len(ranges)


def test_rays_in_an_imported_world_match_the_map_cells(tmp_path):
    yaml_path = lidar_test_map(tmp_path)
    m = read_map(yaml_path)
    report = import_map(yaml_path, tmp_path / "room.xml")
    model = mujoco.MjModel.from_xml_path(str(report.out_xml))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    n = 812
    angles = np.linspace(-0.75 * math.pi, 0.75 * math.pi, n)
    for x, y, yaw in [(1.2, 1.1, 0.3), (3.4, 0.4, 2.0)]:
        vec = np.column_stack((np.cos(yaw + angles), np.sin(yaw + angles), np.zeros(n))).ravel()
        geomid = np.zeros(n, dtype=np.int32)
        dist = np.zeros(n)
        mujoco.mj_multiRay(model, data, np.array([x, y, 0.12]), vec,
                           np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8), 1, -1, geomid, dist,
                           None, n, 25.0)
        ranges = np.where(dist >= 0, dist, np.inf)
        assert_scan_matches_grid(ranges, angles, (x, y), yaw, m, 25.0)


@pytest.mark.slow
def test_map_server_map_imports_into_a_world_whose_lidar_matches_the_map(tmp_path):
    world_mod = pytest.importorskip("sbamp_twin.sim.world")
    lidar_mod = pytest.importorskip("sbamp_twin.sensors.lidar")
    from sbamp_twin.messages import Pose2D

    yaml_path = lidar_test_map(tmp_path)
    m = read_map(yaml_path)
    report = import_map(yaml_path, tmp_path / "room.xml")
    world = world_mod.World(report.out_xml, start=Pose2D(0.9, 1.0, 0.4))
    lidar = lidar_mod.Lidar(world, lidar_mod.LidarConfig(noise_std=0.0),
                            np.random.default_rng(0))
    world.step(20)  # let the car settle on its tyres
    scan = lidar.scan(world.time)
    laser = world.laser_pose()
    assert scan.num_beams == 812
    assert_scan_matches_grid(scan.ranges.astype(np.float64), scan.angles(), laser.xy,
                             laser.theta, m, scan.range_max)
