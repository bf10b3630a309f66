"""The Stack on the car is called from three threads (sensors, control timer, planner):
a control step must never wait for a scan being fused or a plan being fitted."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import pytest

from sbamp_twin.centerline import Centerline
from sbamp_twin.messages import DriveCommand, Odometry, Path, PlanResult, Pose2D, Scan, Twist2D
from sbamp_twin.runtime.config import StackConfig
from sbamp_twin.runtime.stack import Stack

WAIT_S = 20.0  # generous real-time bound: a blocked control step would hit it


def _stack() -> Stack:
    line = Centerline(np.array([[0.0, 0.0], [20.0, 0.0]]), np.full(2, 1.0), np.full(2, 1.0),
                      closed=False)
    stack = Stack(StackConfig(), line, bounds=(-2.0, -2.0, 22.0, 2.0))
    stack.on_odometry(Odometry(0.0, Pose2D(0.0, 0.0, 0.0), Twist2D(0.0)))
    return stack


def _scan(t: float) -> Scan:
    n = 812
    return Scan(t, -0.75 * np.pi, 1.5 * np.pi / (n - 1), 0.05, 25.0,
                np.full(n, 1.5, dtype=np.float32))


def _blocked_in(target: Any, name: str, monkeypatch: pytest.MonkeyPatch
                ) -> tuple[threading.Event, threading.Event]:
    """Make ``target.name`` block until released; returns (entered, release)."""
    entered, release = threading.Event(), threading.Event()
    original = getattr(target, name)

    def blocking(*args: Any, **kwargs: Any) -> Any:
        entered.set()
        assert release.wait(WAIT_S)
        return original(*args, **kwargs)

    monkeypatch.setattr(target, name, blocking)
    return entered, release


def _control_completes_while(stack: Stack, entered: threading.Event, release: threading.Event,
                             work: Any) -> DriveCommand:
    worker = threading.Thread(target=work)
    worker.start()
    try:
        assert entered.wait(WAIT_S), "the slow call never started"
        done: list[DriveCommand] = []
        control = threading.Thread(target=lambda: done.append(stack.control(0.05)[0]))
        control.start()
        control.join(WAIT_S / 2)
        alive = control.is_alive()
    finally:
        release.set()
        worker.join(WAIT_S)
    assert not alive, "control waited for the slow call"
    control.join(WAIT_S)
    return done[0]


def test_control_runs_while_a_plan_is_being_fitted(monkeypatch: pytest.MonkeyPatch) -> None:
    stack = _stack()
    entered, release = _blocked_in(stack.controller, "prepare_plan", monkeypatch)
    plan = PlanResult(0.01, "solved", Path(0.01, np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])),
                      np.array([2.0, 0.0]))
    _control_completes_while(stack, entered, release, lambda: stack.on_plan(plan))
    assert stack.controller.stats.plans_received == 1  # adopted once the fit finished


def test_control_runs_while_a_scan_is_fused_into_the_map(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    stack = _stack()
    entered, release = _blocked_in(stack.mapper, "update", monkeypatch)
    _control_completes_while(stack, entered, release, lambda: stack.on_scan(_scan(0.01)))


def test_control_runs_while_the_collision_map_is_built(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    stack = _stack()
    entered, release = _blocked_in(stack.mapper, "collision_map", monkeypatch)
    requests: list[Any] = []
    _control_completes_while(stack, entered, release,
                             lambda: requests.append(stack.plan_request(0.01)))
    assert requests[0] is not None
