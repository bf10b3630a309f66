"""Run metrics: recovery, rates and handoff jumps from hand-made event sequences."""

from __future__ import annotations

import numpy as np
import pytest

from sbamp_twin.centerline import Centerline
from sbamp_twin.messages import ControllerState, DriveCommand, Path, PlanResult, Pose2D
from sbamp_twin.metrics import RunMetrics, point_to_polyline_distance


def straight() -> Centerline:
    xs = np.linspace(0.0, 40.0, 201)
    pts = np.column_stack((xs, np.zeros_like(xs)))
    return Centerline(pts, np.full(201, 3.5), np.full(201, 3.5), closed=False)


def test_point_to_polyline_distance() -> None:
    line = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert point_to_polyline_distance(np.array([0.5, 0.3]), line) == pytest.approx(0.3)
    assert point_to_polyline_distance(np.array([2.0, 0.5]), line) == pytest.approx(1.0)


def test_recovery_needs_both_closeness_and_progress() -> None:
    m = RunMetrics(straight(), recovery_distance_m=0.5, recovery_progress_m=0.5)
    m.on_pose(0.0, Pose2D(5.0, 0.0, 0.0))
    m.on_disturbance(1.0, "translation", 2.5)
    m.on_teleported(Pose2D(5.0, 2.5, 0.0))
    # Driving back to the line without progress is not yet a recovery.
    m.on_pose(2.0, Pose2D(5.0, 0.3, 0.0))
    assert not m.disturbances[0].recovered
    m.on_pose(3.0, Pose2D(5.6, 0.2, 0.0))
    rec = m.disturbances[0]
    assert rec.recovered and rec.time_to_recover_s == pytest.approx(2.0)


def test_collision_before_recovery_marks_the_disturbance_failed() -> None:
    m = RunMetrics(straight())
    m.on_pose(0.0, Pose2D(5.0, 0.0, 0.0))
    m.on_disturbance(1.0, "rotation", 1.5)
    m.on_collision(1.5)
    m.on_pose(3.0, Pose2D(7.0, 0.0, 0.0))
    out = m.summary(10.0)
    assert out["collisions"] == 1
    assert out["disturbances"][0]["recovered"] is False
    assert out["disturbances"][0]["failure"] == "collision"


def test_rates_and_command_jump_at_handoffs() -> None:
    m = RunMetrics(straight(), window_s=1.0)
    state = ControllerState(stamp=0.0, arm="sbamp", valid_reference=True)
    path = Path(0.0, np.array([[0.0, 0.0], [10.0, 0.0]]))
    m.on_disturbance(0.0, "translation", 1.0)
    for k in range(60):
        t = k / 60.0
        if k == 30:
            m.on_plan(t, PlanResult(t, "solved", path, np.array([10.0, 0.0]), iterations=5), 0.01)
        speed = 1.0 if k < 30 else 0.8
        m.on_command(Pose2D(t, 0.1, 0.0), DriveCommand(t, speed, 0.0), state)
    out = m.summary(1.0)
    assert out["valid_command_rate_hz"] == pytest.approx(60.0)
    assert out["post_disturbance_valid_command_rate_hz"] == pytest.approx(60.0)
    assert out["planner_solution_rate_hz"] == pytest.approx(1.0)
    assert out["max_command_jump"]["speed"] == pytest.approx(0.2)
    assert out["tracking_error_rms_m"] == pytest.approx(0.1)


def test_progress_is_unwrapped_on_a_loop() -> None:
    a = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    loop = Centerline(np.column_stack((5 * np.cos(a), 5 * np.sin(a))), np.ones(200),
                      np.ones(200), closed=True)
    m = RunMetrics(loop)
    for k in range(0, 401):
        th = 2 * np.pi * k / 200
        m.on_pose(float(k), Pose2D(5 * np.cos(th), 5 * np.sin(th), 0.0))
    assert m.progress_m == pytest.approx(2 * loop.length, rel=1e-3)
