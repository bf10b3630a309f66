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
