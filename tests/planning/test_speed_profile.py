from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from sbamp_twin.params import CarParams
from sbamp_twin.planning.config import SpeedProfileConfig
from sbamp_twin.planning.speed_profile import (
    GGLimits,
    PathSpeedProfile,
    closed_line_profile,
    fillet_curvature,
    lap_time,
    path_profile,
    plan_horizon,
    plan_limits,
    planning_horizon,
    profile_speeds,
)

accel = st.floats(0.5, 15.0)
limits_st = st.builds(GGLimits, lateral=accel, accel=accel, brake=accel, v_max=st.floats(0.5, 12))
paths = st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)), min_size=2, max_size=8)


@settings(max_examples=60, deadline=None)
@given(pts=paths, lim=limits_st, v0=st.floats(0.0, 15.0))
def test_profile_respects_every_limit(pts, lim, v0):
    s, kappa = fillet_curvature(np.array(pts), 0.1)
    v = profile_speeds(s, kappa, lim, v_start=v0, v_end=0.0)
    assert np.all(v >= 0) and np.all(v <= lim.v_max + 1e-9)
    assert v[-1] == 0.0 and v[0] <= v0 + 1e-9
    assert np.all(v**2 * kappa <= lim.lateral * (1 + 1e-9) + 1e-9)  # cornering
    dv2 = np.diff(v**2) / (2 * np.maximum(np.diff(s), 1e-12))
    assert np.all(dv2 <= lim.accel + 1e-6) and np.all(dv2 >= -lim.brake - 1e-6)


@settings(max_examples=40, deadline=None)
@given(pts=paths, lim=limits_st, grow=st.floats(1.0, 3.0))
# found by CI: a speed exactly at a corner's limit left a rounding-error spare of 1 ulp,
# whose sqrt (1.5e-8) was taken for grip
@example(pts=[(1.0, 3.0), (0.0, 1.0), (0.0, 0.0)], lim=GGLimits(1.0, 1.0, 1.0, 2.0),
         grow=1.0000000000000002)
def test_more_grip_never_lowers_a_speed(pts, lim, grow):
    s, kappa = fillet_curvature(np.array(pts), 0.1)
    v = profile_speeds(s, kappa, lim, v_start=lim.v_max, v_end=0.0)
    more = GGLimits(lim.lateral * grow, lim.accel * grow, lim.brake * grow, lim.v_max)
    assert np.all(profile_speeds(s, kappa, more, v_start=lim.v_max, v_end=0.0) >= v - 1e-9)


def test_straight_line_profile_is_the_closed_form():
    lim = GGLimits(lateral=6.0, accel=4.0, brake=5.0, v_max=5.0)
    s, v = path_profile(np.array([[0.0, 0.0], [10.0, 0.0]]), lim, v_start=1.0, spacing=0.05)
    expect = np.minimum.reduce([np.full_like(s, 5.0), np.sqrt(1.0 + 2 * 4.0 * s),
                                np.sqrt(2 * 5.0 * (s[-1] - s))])
    np.testing.assert_allclose(v, expect, atol=0.05)


def test_a_corner_slows_the_car_to_the_lateral_limit_and_only_there():
    lim = GGLimits(lateral=2.0, accel=8.0, brake=5.0, v_max=6.0)
    path = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]])  # a 90 deg vertex at s = 20
    s, kappa = fillet_curvature(path, 0.1)
    r = 10.0 / math.tan(math.pi / 4)  # fillet of tangent length 10 m: radius 10 m
    assert kappa.max() == pytest.approx(1.0 / r)
    v = profile_speeds(s, kappa, lim, v_start=0.0, v_end=None)
    assert v[np.argmin(np.abs(s - 20.0))] == pytest.approx(math.sqrt(2.0 * r), rel=1e-6)
    assert v[np.argmin(np.abs(s - 5.0))] == pytest.approx(6.0)  # before braking starts


def test_closed_circle_runs_at_the_lateral_limit_and_lap_time_matches():
    r, lim = 5.0, GGLimits(lateral=5.0, accel=5.0, brake=5.0, v_max=20.0)
    a = np.linspace(0, 2 * math.pi, 3000, endpoint=False)
    s, kappa, v = closed_line_profile(np.column_stack((r * np.cos(a), r * np.sin(a))), lim)
    np.testing.assert_allclose(kappa, 1.0 / r, rtol=1e-3)
    np.testing.assert_allclose(v, math.sqrt(5.0 * r), rtol=1e-3)
    total = 2 * math.pi * r
    assert lap_time(s, v, total) == pytest.approx(total / math.sqrt(5.0 * r), rel=1e-3)


def test_path_profile_is_queried_at_the_nearest_path_point():
    lim = GGLimits(lateral=5.0, accel=5.0, brake=2.0, v_max=4.0)
    prof = PathSpeedProfile(np.array([[0.0, 0.0], [10.0, 0.0]]), lim)
    assert prof.arc_length(np.array([3.0, 0.5])) == pytest.approx(3.0)
    assert prof.speed_at(np.array([3.0, 0.0])) == pytest.approx(4.0)
    assert prof.speed_at(np.array([9.5, 0.0])) == pytest.approx(math.sqrt(2 * 2.0 * 0.5), abs=0.05)


def test_horizon_covers_stopping_reaction_and_margin():
    car = CarParams(max_decel=8.0)
    cfg = SpeedProfileConfig(brake_fraction=0.5, reaction_s=0.3, horizon_margin_m=1.0)
    v = 5.0
    assert plan_horizon(cfg, car, v) == pytest.approx(v**2 / (2 * 4.0) + 0.3 * v + 1.0)
    assert planning_horizon(0.0, 4.0, 0.3, 1.0) == 1.0
    # at that horizon, a plan braking to its end still allows the nominal speed after the
    # car has driven the reaction distance
    lim = plan_limits(cfg, car, v)
    prof = PathSpeedProfile(np.array([[0.0, 0.0], [plan_horizon(cfg, car, v), 0.0]]), lim)
    assert prof.speed_at(np.array([0.3 * v, 0.0])) == pytest.approx(v)


def test_bad_fractions_are_refused():
    with pytest.raises(ValidationError, match="brake_fraction"):
        SpeedProfileConfig(brake_fraction=0.0)


def _arc_length_numpy(points: np.ndarray, xy: np.ndarray) -> float:
    """The numpy expression the compiled ``PathSpeedProfile.arc_length`` replaced."""
    a, seg = points[:-1], np.diff(points, axis=0)
    len2 = np.maximum((seg * seg).sum(1), 1e-12)
    cum = np.concatenate(([0.0], np.cumsum(np.sqrt((seg * seg).sum(1)))))
    u = np.clip(np.einsum("ij,ij->i", xy - a, seg) / len2, 0.0, 1.0)
    d = a + u[:, None] * seg - xy
    j = int(np.argmin((d * d).sum(1)))
    return float(cum[j] + u[j] * math.sqrt(len2[j]))


@settings(max_examples=60, deadline=None)
@given(pts=paths, xy=st.tuples(st.floats(-25, 25), st.floats(-25, 25)))
def test_path_arc_length_is_bit_identical_to_the_numpy_expression(pts, xy):
    points = np.array(pts)
    profile = PathSpeedProfile(points, GGLimits(5.0, 5.0, 5.0, 3.0))
    q = np.array(xy)
    assert profile.arc_length(q) == _arc_length_numpy(points, q)
