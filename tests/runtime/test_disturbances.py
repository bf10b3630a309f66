"""Disturbance schedules: campaigns are seeded and teleports never land in a wall."""

from __future__ import annotations

import numpy as np
import pytest

from sbamp_twin.centerline import Centerline
from sbamp_twin.messages import Pose2D
from sbamp_twin.runtime.disturbances import CampaignDraw, resolve_teleport, schedule
from sbamp_twin.scenario import Campaign, Teleport


def corridor() -> Centerline:
    xs = np.linspace(0, 20, 101)
    return Centerline(np.column_stack((xs, 0 * xs)), np.ones(101), np.ones(101), closed=False)


def test_campaign_is_reproducible_and_spaced() -> None:
    camp = Campaign(count=20, start_s=5, min_spacing_s=6, max_spacing_s=9)
    a = schedule((), camp, np.random.default_rng(3))
    b = schedule((), camp, np.random.default_rng(3))
    assert a == b and len(a) == 20
    times = np.array([s.at for s in a])
    assert times[0] == 5 and np.all(np.diff(times) >= 6) and np.all(np.diff(times) <= 9)
    kinds = {s.spec.kind for s in a}
    assert kinds == {"translation", "rotation"}


def test_lateral_campaign_shift_stays_inside_the_free_width() -> None:
    cl = corridor()
    for sign in (-1.0, 1.0):
        dx, dy, dth = resolve_teleport(CampaignDraw("translation", 0.9, sign),
                                       Pose2D(5.0, 0.5 * sign, 0.0), cl, half_width=0.155)
        assert dth == 0.0 and dx == pytest.approx(0.0)
        assert abs(0.5 * sign + dy) <= 1.0 - 0.155 - 0.15 + 1e-9
        assert abs(dy) >= 0.45  # clipped shifts flip side rather than vanish


def test_track_frame_teleport_rotates_with_the_centerline() -> None:
    a = np.linspace(0, np.pi / 2, 50)
    arc = Centerline(np.column_stack((10 * np.cos(a), 10 * np.sin(a))), np.ones(50),
                     np.ones(50), closed=False)
    tel = Teleport(kind="teleport", at=0.0, dx=0.0, dy=1.0, frame="track")
    dx, dy, _ = resolve_teleport(tel, Pose2D(10.0, 0.0, np.pi / 2), arc, 0.155)
    # At (10, 0) the line heads +y, so "left" is -x.
    assert dx == pytest.approx(-1.0, abs=0.05) and dy == pytest.approx(0.0, abs=0.05)


def test_campaign_draw_avoids_poses_next_to_obstacles() -> None:
    cl = corridor()
    wall_left = lambda p: 1.0 - p.y  # noqa: E731 - clearance to a wall at y = 1
    draw = CampaignDraw("translation", 0.6, 1.0)
    _, dy, _ = resolve_teleport(draw, Pose2D(5.0, 0.0, 0.0), cl, 0.155,
                                 clearance=wall_left, min_clearance=0.5)
    assert dy < 0  # the drawn shift towards the wall was mirrored
    rot = CampaignDraw("rotation", 1.0, 1.0)
    facing = lambda p: 0.1 if p.theta > 0 else 1.0  # noqa: E731
    assert resolve_teleport(rot, Pose2D(5.0, 0.0, 0.0), cl, 0.155,
                            clearance=facing)[2] == pytest.approx(-1.0)


def test_campaign_shift_never_passes_through_a_wall_the_line_widths_miss() -> None:
    # An imported map whose centerline widths are wrong: 3 m of "free width" to the left,
    # but a wall at y = 0.45. The drawn shift to the left would jump it.
    xs = np.linspace(0, 20, 101)
    wide = Centerline(np.column_stack((xs, 0 * xs)), np.ones(101), np.full(101, 3.0),
                      closed=False)
    wall_at = 0.45
    through = lambda a, b: min(a.y, b.y) < wall_at < max(a.y, b.y)  # noqa: E731
    draw = CampaignDraw("translation", 0.9, 1.0)
    _, dy, _ = resolve_teleport(draw, Pose2D(5.0, 0.0, 0.0), wide, 0.155,
                                clearance=lambda p: 1.0, blocked=through)
    assert dy < 0  # mirrored, to the side without the wall


def test_campaign_draw_with_no_free_place_leaves_the_car_where_it_is() -> None:
    from sbamp_twin.runtime.disturbances import NO_MOVE

    draw = CampaignDraw("rotation", 1.0, 1.0)
    boxed_in = lambda p: -0.01  # noqa: E731 - every candidate overlaps something
    assert resolve_teleport(draw, Pose2D(5.0, 0.0, 0.0), corridor(), 0.155,
                            clearance=boxed_in) is NO_MOVE
