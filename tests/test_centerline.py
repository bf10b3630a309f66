"""The centerline reader and its geometry."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sbamp_twin.centerline import Centerline
from sbamp_twin.errors import TrackError


def square_loop(n_side: int = 10) -> Centerline:
    t = np.linspace(0, 1, n_side, endpoint=False)
    pts = np.vstack([np.column_stack((t * 4, 0 * t)), np.column_stack((4 + 0 * t, t * 4)),
                     np.column_stack((4 - t * 4, 4 + 0 * t)), np.column_stack((0 * t, 4 - 4 * t))])
    return Centerline(pts, np.ones(len(pts)), np.ones(len(pts)), closed=True)


def test_csv_round_trip_and_loop_inference(tmp_path: Path) -> None:
    loop = square_loop()
    path = tmp_path / "loop.csv"
    loop.to_csv(path)
    back = Centerline.from_csv(path)
    assert back.closed
    np.testing.assert_allclose(back.points, loop.points, atol=1e-4)
    assert back.length == pytest.approx(16.0)
    assert path.read_text().startswith("# x_m, y_m, w_tr_right_m, w_tr_left_m")


def test_open_line_is_not_a_loop(tmp_path: Path) -> None:
    path = tmp_path / "line.csv"
    path.write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n0,0,1,1\n1,0,1,1\n2,0,1,1\n")
    line = Centerline.from_csv(path)
    assert not line.closed and line.length == pytest.approx(2.0)


def test_bad_files_raise_track_errors(tmp_path: Path) -> None:
    with pytest.raises(TrackError, match="not found"):
        Centerline.from_csv(tmp_path / "missing.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\nfoo,bar\n")
    with pytest.raises(TrackError):
        Centerline.from_csv(bad)


@pytest.fixture(scope="module", autouse=True)
def _kernels_loaded() -> None:
    """Load the projection kernels once before the timed property tests: the first call
    loads numba (~1 s), which run alone would exceed hypothesis' 200 ms deadline."""
    square_loop().project(np.array([1.0, 0.1]), hint=3)
    square_loop().project(np.array([1.0, 0.1]))


@given(st.floats(0.0, 15.99), st.floats(-0.9, 0.9))
def test_project_inverts_point_at_with_signed_lateral(s: float, lateral: float) -> None:
    loop = square_loop()
    base = loop.point_at(s)
    _, _, i = loop.project(base)
    heading = loop.headings()[i]
    normal = np.array([-np.sin(heading), np.cos(heading)])
    s2, lat2, _ = loop.project(base + lateral * normal)
    corner_dist = np.min(np.abs(s - np.array([0.0, 4.0, 8.0, 12.0, 16.0])))
    if corner_dist > 1.0:  # away from the corners the foot point is unique
        assert s2 == pytest.approx(s, abs=1e-6)
        assert lat2 == pytest.approx(lateral, abs=1e-6)


def test_progress_takes_the_short_way_round_a_loop() -> None:
    loop = square_loop()
    assert loop.progress(15.5, 0.5) == pytest.approx(1.0)
    assert loop.progress(0.5, 15.5) == pytest.approx(-1.0)


@given(st.floats(0.0, 15.99), st.floats(-0.9, 0.9), st.integers(0, 39))
def test_hinted_projection_equals_the_global_one(s: float, lateral: float, hint: int) -> None:
    loop = square_loop()
    base = loop.point_at(s)
    p = base + np.array([0.3 * lateral, -0.2 * lateral])
    full = loop.project(p)
    hinted = loop.project(p, hint=hint, window=3)
    # Both find the nearest foot point (ties at corners may pick either segment).
    assert abs(hinted[1]) == pytest.approx(abs(full[1]), abs=1e-9)
    np.testing.assert_allclose(np.linalg.norm(loop.point_at(hinted[0]) - p), abs(full[1]),
                               atol=1e-9)


# -- centerline CSVs as other tools write them ----------------------------------------------
_ROWS = [(0.0, 0.0, 0.8, 0.7), (1.0, 0.0, 0.8, 0.7), (2.0, 0.5, 0.9, 0.6), (3.0, 1.0, 1.0, 0.5)]


def _body(fmt: str, rows: list[tuple[float, ...]] = _ROWS) -> str:
    return "".join(fmt.format(*r) for r in rows)


@pytest.mark.parametrize("text", [
    "# x_m, y_m, w_tr_right_m, w_tr_left_m\n" + _body("{},{},{},{}\n"),  # f1tenth_racetracks
    "x_m,y_m,w_tr_right_m,w_tr_left_m\n" + _body("{},{},{},{}\n"),  # pandas: header, no '#'
    "\ufeff# x_m, y_m, w_tr_right_m, w_tr_left_m\n" + _body("{}, {}, {}, {}\n"),  # BOM
    "\ufeffx_m,y_m,w_tr_right_m,w_tr_left_m\r\n" + _body("{},{},{},{}\r\n"),  # BOM + CRLF
    _body("{} {} {} {}\n"),  # spaces, no header
    "# x y wr wl\n" + _body("{}\t{}\t{}\t{}\n"),  # tabs
    "# x_m; y_m; w_tr_right_m; w_tr_left_m\n" + _body("{};{};{};{}\n"),  # semicolons
    "# x_m, y_m, w_tr_right_m, w_tr_left_m\n" + _body("  {} ,  {} , {} , {},  \n") + "\n  \n",
    "w_tr_left_m,w_tr_right_m,y_m,x_m\n" + _body("{3},{2},{1},{0}\n"),  # named, reordered
    "# x_m, y_m, w_tr_right_m, w_tr_left_m\n" + _body("{},{},{},{}\n", [r for r in _ROWS
                                                                       for _ in (0, 1)]),
])
def test_centerline_csv_variants_read_the_same_line(tmp_path: Path, text: str) -> None:
    path = tmp_path / "line.csv"
    path.write_bytes(text.encode("utf-8"))
    line = Centerline.from_csv(path)
    rows = np.array(_ROWS)
    np.testing.assert_array_equal(line.points, rows[:, :2])
    np.testing.assert_array_equal(line.w_right, rows[:, 2])
    np.testing.assert_array_equal(line.w_left, rows[:, 3])
    assert not line.closed


def test_race_line_columns_are_found_by_name(tmp_path: Path) -> None:
    # f1tenth_racetracks' *_raceline.csv: two comment lines, then the named header
    path = tmp_path / "raceline.csv"
    path.write_text("# 8288b625\n# 603fd398\n# s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps\n"
                    + _body("0.0;{};{};0.1;0.0;8.0\n"))
    line = Centerline.from_csv(path)
    np.testing.assert_array_equal(line.points, np.array(_ROWS)[:, :2])
    assert np.all(line.w_right == 1.0) and np.all(line.w_left == 1.0)  # no widths: 1 m


def test_a_repeated_first_point_closes_the_loop_without_a_zero_segment(tmp_path: Path) -> None:
    loop = square_loop()
    rows = np.column_stack((loop.points, loop.w_right, loop.w_left))
    path = tmp_path / "loop.csv"
    np.savetxt(path, np.vstack((rows, rows[:1])), delimiter=",")
    back = Centerline.from_csv(path)
    assert back.closed and len(back) == len(loop)
    assert back.length == pytest.approx(16.0)
    # a loop whose points are each written twice stays a loop (median spacing 0 before)
    np.savetxt(path, np.repeat(rows, 2, axis=0), delimiter=",")
    twice = Centerline.from_csv(path)
    assert twice.closed and len(twice) == len(loop)


@pytest.mark.parametrize(("text", "reason"), [
    ("", "no data rows"),
    ("# x_m, y_m\n", "no data rows"),
    ("hello world\nfoo bar\n", "line 1: header 'hello world' names no x and y"),
    ("0,0,1,1\n1,0,1,1\n2,0\n", "line 3: 2 field(s), but line 1 has 4"),
    ("0,0,1,1\n1,0,nan,1\n2,0,1,1\n", "line 2: the right width must be a finite number >= 0"),
    ("0,0,1,1\n1,0,1,-0.5\n2,0,1,1\n", "line 2: the left width must be a finite number >= 0"),
    ("0,0,1,1\n1,inf,1,1\n2,0,1,1\n", "line 2: x and y must be finite"),
    ("0,0,1,1\n1,abc,1,1\n", "line 2: y 'abc' is not a number"),
    ("1,2\n1,2\n", "at least 2 distinct points, got 1"),
    ("7\n8\n", "line 1: 1 field(s), a centerline needs x and y"),
])
def test_unreadable_centerlines_name_the_line_and_reason(tmp_path: Path, text: str,
                                                         reason: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(TrackError) as err:
        Centerline.from_csv(path)
    message = str(err.value)
    assert reason in message and str(path) in message and "\n" not in message
