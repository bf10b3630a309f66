"""The ``policy`` arm: any controller, a function from an observation to an action.

The runtime drives a ``PolicyStack`` exactly as it drives the ``Stack`` (sensor messages,
then a control step at the control rate, the same safety layer), so an outside
controller meets the same scenarios, disturbances, metrics and recordings as SBAMP and
pure pursuit. The action is ``(steering_angle, speed)`` (rad, m/s; f1tenth_gym's order).

Where the action comes from: the function named by the scenario (``policy:
module:function``, or a ``path/to/file.py:function``), or, when the gymnasium / dm_env
environments drive the run, whatever the agent passed to ``step`` (``set_action``).
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sbamp_twin.controllers.safety import SafetyLayer
from sbamp_twin.errors import UserInputError
from sbamp_twin.messages import (
    Arm,
    ControllerState,
    DriveCommand,
    OccupancyGrid,
    Odometry,
    PlanResult,
    Scan,
)
from sbamp_twin.runtime.config import StackConfig

if TYPE_CHECKING:  # the Stack (planner, numba kernels) is not needed to run a policy
    from sbamp_twin.runtime.stack import PlanRequest

Observation = dict[str, Any]
Policy = Callable[[Observation], Any]


class PolicyError(UserInputError):
    """A policy that cannot be loaded, or an action that is not (steering, speed)."""


def make_observation(scan: Scan | None, odom: Odometry | None, t: float, *, num_beams: int,
                     range_max: float, collision: bool, progress_m: float,
                     laps: int) -> Observation:
    """The observation dict every interface shares (see ``docs/environments.md``).

    ``scan``: float32 ranges of the latest sweep with REP 117's out-of-range values mapped
    into [0, range_max] (no return reads range_max, too close reads 0); ``pose`` (x, y,
    theta) and ``twist`` (vx, vy, omega in base_link) from the odometry the stack sees;
    ``collision`` 1 while the chassis touches anything; ``progress`` (metres along the
    centerline since the start, completed laps); ``time`` in s of sim time.
    """
    if scan is None:
        ranges = np.full(num_beams, range_max, dtype=np.float32)
    else:
        r = scan.ranges
        ranges = np.where(np.isnan(r) | (r > range_max), range_max, r)
        ranges = np.clip(ranges, 0.0, range_max).astype(np.float32)
    if odom is None:
        pose, twist = np.zeros(3), np.zeros(3)
    else:
        pose = odom.pose.as_array()
        twist = np.array([odom.twist.vx, odom.twist.vy, odom.twist.omega], dtype=np.float64)
    return {
        "scan": ranges,
        "pose": pose,
        "twist": twist,
        "collision": int(collision),
        "progress": np.array([progress_m, float(laps)], dtype=np.float64),
        "time": np.array([t], dtype=np.float64),
    }


def load_policy(spec: str, field: str = "policy") -> Policy:
    """Import ``module:function`` (or ``file.py:function``); errors name ``field``."""
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise PolicyError(f"field '{field}': expected 'module:function', got {spec!r}")
    try:
        if module_name.endswith(".py"):
            path = Path(module_name).expanduser()
            if not path.is_file():
                raise PolicyError(f"field '{field}': policy file not found: {path}")
            mod_spec = importlib.util.spec_from_file_location(path.stem, path)
            assert mod_spec is not None and mod_spec.loader is not None
            module = importlib.util.module_from_spec(mod_spec)
            mod_spec.loader.exec_module(module)
        else:
            if "" not in sys.path and str(Path.cwd()) not in sys.path:
                sys.path.insert(0, str(Path.cwd()))  # as `python -m` would: ./my_policy.py
            module = importlib.import_module(module_name)
    except PolicyError:
        raise
    except Exception as exc:  # the user's module failed to import: say which and why
        raise PolicyError(f"field '{field}': cannot import {module_name!r}: "
                          f"{type(exc).__name__}: {exc}") from None
    fn = getattr(module, attr, None)
    if fn is None or not callable(fn):
        raise PolicyError(f"field '{field}': {module_name!r} has no callable {attr!r}")
    return fn


def to_command(action: Any, t: float) -> DriveCommand:
    """``(steering_angle, speed)`` -> DriveCommand; a (1, 2) array (f1tenth_gym) is fine."""
    try:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise PolicyError(f"an action must be (steering_angle, speed), got {action!r}") from None
    if a.shape != (2,):
        raise PolicyError(f"an action must be (steering_angle, speed), got shape {a.shape}")
    return DriveCommand(t, speed=float(a[1]), steering_angle=float(a[0]))


class PolicyStack:
    """Stands where the ``Stack`` stands for the ``policy`` arm: keeps the latest scan and
    odometry, asks the policy for an action at each control step and passes it through
    the safety layer (``safety=False``: only the car's actuator limits, in the World)."""

    arm: Arm = "policy"

    def __init__(self, config: StackConfig, policy: str | Policy | None,
                 observe: Callable[[float], Observation], *, safety: bool = True) -> None:
        self.config = config
        self.policy: Policy | None = load_policy(policy) if isinstance(policy, str) else policy
        self.observe = observe
        self.safety = SafetyLayer(config.safety, config.car)
        self.safety_enabled = safety
        self.scan: Scan | None = None
        self.odom: Odometry | None = None
        self._action: Any = None

    # -- the Stack's interface, as the runtime drives it ----------------------------------
    # As in the Stack, what the safety layer refuses (non-finite, stale, broken headers)
    # never reaches the controller; with the layer off the policy sees everything.
    def on_odometry(self, odom: Odometry) -> None:
        if self.safety.on_odometry(odom) or not self.safety_enabled:
            self.odom = odom

    def on_scan(self, scan: Scan) -> None:
        if self.safety.on_scan(scan).usable or not self.safety_enabled:
            self.scan = scan

    def plan_request(self, t: float) -> None:
        return None  # no planner: the policy is the whole controller

    def on_plan(self, result: PlanResult) -> None:  # pragma: no cover - never called
        pass

    def run_planner(self, request: PlanRequest) -> PlanResult:  # pragma: no cover
        raise RuntimeError("the policy arm has no planner (plan_request is always None)")

    def grid_message(self, stamp: float) -> OccupancyGrid:  # pragma: no cover
        raise RuntimeError("the policy arm has no occupancy grid (it never plans)")

    def set_action(self, action: Any) -> None:
        """The next control step's action (an environment's ``step``)."""
        self._action = action

    def control(self, t: float) -> tuple[DriveCommand, ControllerState]:
        action = self.policy(self.observe(t)) if self.policy is not None else self._action
        valid = action is not None
        command = to_command(action, t) if valid else DriveCommand(t, 0.0, 0.0)  # stand still
        valid = valid and math.isfinite(command.speed) and math.isfinite(command.steering_angle)
        if self.safety_enabled:
            command = self.safety.filter(command, t)
        elif action is not None and not valid:
            raise PolicyError(f"the policy's action is not finite: {action!r} "
                              "(with the safety layer off nothing can sanitise it)")
        return command, ControllerState(stamp=t, arm=self.arm, valid_reference=valid)
