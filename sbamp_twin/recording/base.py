"""The interface between the runtime and the recorders.

The runtime calls ``set_time`` and then any ``log_*`` for what happened at that instant;
messages carry their own stamps. Recorders must be cheap (the whole stack must run far
faster than real time) and must leave readable files after ``close()``, which the runtime
calls on a normal end and on Ctrl-C / SIGTERM; on a failure it calls ``discard()`` where a
recorder has one (``StagedRecorder``), so a broken run never replaces an earlier one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from sbamp_twin.messages import (
    ControllerState,
    DriveCommand,
    FloatArray,
    Obstacle,
    OccupancyGrid,
    Odometry,
    PlanResult,
    Pose2D,
    Scan,
    Waypoint,
)
from sbamp_twin.outputs import commit, discard
from sbamp_twin.params import CarParams

RRD_NAME = "recording.rrd"  # the Rerun recording of a run
MCAP_NAME = "run.mcap"  # the ROS 2 log of a run


@dataclass(frozen=True)
class StaticScene:
    """What does not change during a run: walls, centerline, the car's geometry."""

    track_name: str
    walls: list[Obstacle]
    centerline: FloatArray  # (N, 2)
    centerline_closed: bool
    car: CarParams
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax
    metadata: dict[str, str] = field(default_factory=dict)


# Builds the map's grid message with the given stamp, from the mapper's state when called.
# ``log_grid_from(make)`` is how the runtime offers the grid of a planning cycle: building
# it costs ~2-3 ms per 100k cells (~50 ms for a whole 82 m square map), so a recorder calls
# ``make`` only for the grids it keeps (at most one per ``grid_period_s``), and once more
# at close for the final map if a newer grid was offered since the last one it kept.
GridSource = Callable[[float], OccupancyGrid]

# Grid cells a recorder takes in per simulated second, at most (unless ``full_rate``): in a
# run a grid costs ~25 ns per cell to build and record (more than the build alone: its
# ~1 MB of temporaries evict the stack's data from the caches), whatever is known of it,
# and grids were the largest part of what recording costs. So a map of more cells is
# recorded less often than once per second: the built-in tracks' grids (120-130k cells)
# and the 20 m rolling window of a big map (160k) every 2-2.7 s, the race circuit's
# ~480k cells every 8 s, ~1.5 ms per simulated second. A recorder also takes the first
# grid offered after an event (a disturbance, an obstacle, a collision: the map then
# shows the aftermath at once), and the map as it is at the end at close.
GRID_CELLS_PER_S = 60_000

# Least sim time between two DS fields in recording.rrd (unless ``full_rate``): the field
# changes with each plan (4 Hz), so 5 Hz shows every fitted field; the runtime samples it
# no more often than this (a sample of the 49-point grid is one compiled call, a few us).
FIELD_PERIOD_S = 0.2


def grid_period(base_s: float, cells: int) -> float:
    """Least sim time between two recorded grids of ``cells`` cells."""
    return max(base_s, cells / GRID_CELLS_PER_S)


@runtime_checkable
class Recorder(Protocol):
    def begin(self, scene: StaticScene) -> None: ...
    def set_time(self, t: float, step: int) -> None: ...
    def log_truth(self, pose: Pose2D, speed: float, steering: float) -> None: ...
    def log_odometry(self, odom: Odometry) -> None: ...
    def log_scan(self, scan: Scan, laser_pose: Pose2D) -> None: ...
    def log_grid(self, grid: OccupancyGrid) -> None: ...
    def log_grid_from(self, make: GridSource) -> None: ...
    def log_waypoint(self, waypoint: Waypoint) -> None: ...
    def log_plan(self, result: PlanResult) -> None: ...
    def log_command(self, command: DriveCommand, state: ControllerState) -> None: ...
    def log_obstacles(self, obstacles: list[Obstacle]) -> None: ...
    def log_event(self, kind: str, text: str) -> None: ...
    def log_scalars(self, values: dict[str, float]) -> None: ...
    def close(self) -> None: ...


class NullRecorder:
    """Records nothing (sweeps default to metrics only)."""

    def begin(self, scene: StaticScene) -> None: ...
    def set_time(self, t: float, step: int) -> None: ...
    def log_truth(self, pose: Pose2D, speed: float, steering: float) -> None: ...
    def log_odometry(self, odom: Odometry) -> None: ...
    def log_scan(self, scan: Scan, laser_pose: Pose2D) -> None: ...
    def log_grid(self, grid: OccupancyGrid) -> None: ...
    def log_grid_from(self, make: GridSource) -> None: ...
    def log_waypoint(self, waypoint: Waypoint) -> None: ...
    def log_plan(self, result: PlanResult) -> None: ...
    def log_command(self, command: DriveCommand, state: ControllerState) -> None: ...
    def log_obstacles(self, obstacles: list[Obstacle]) -> None: ...
    def log_event(self, kind: str, text: str) -> None: ...
    def log_scalars(self, values: dict[str, float]) -> None: ...
    def close(self) -> None: ...


class MultiRecorder:
    """Fans every call out to several recorders; ``close`` closes all, even if one fails."""

    def __init__(self, recorders: list[Recorder]) -> None:
        self.recorders = list(recorders)

    def __getattr__(self, name: str) -> Any:
        # begin / set_time / log_*: one fan-out function per name, built on first use and
        # cached on the instance (this is called per event, so no closure per call).
        if name != "begin" and name != "set_time" and not name.startswith("log_"):
            raise AttributeError(name)
        # a recorder whose class says it ignores this call (MCAP: ground truth) is skipped
        recorders = [r for r in self.recorders
                     if name not in getattr(type(r), "IGNORED_CALLS", ())]
        methods = [getattr(r, name) for r in recorders]
        fan_out: Callable[..., None]
        if name == "set_time" and len(recorders) >= 2 and all(map(_plain_clock, recorders)):
            fan_out = _clock_setter(recorders)
        elif not methods:

            def fan_out(*args: Any) -> None:
                return None
        elif len(methods) == 1:
            fan_out = methods[0]
        elif len(methods) == 2:  # the usual pair (Rerun and MCAP): no loop per event
            fan_out = _pair(name, *methods)
        else:

            def fan_out(*args: Any) -> None:
                for method in methods:
                    method(*args)

        setattr(self, name, fan_out)
        return fan_out

    def log_grid_from(self, make: GridSource) -> None:
        """One build of the grid for all recorders that want it at the same stamp."""
        built: dict[float, OccupancyGrid] = {}

        def once(stamp: float) -> OccupancyGrid:
            grid = built.get(stamp)
            if grid is None:
                grid = built[stamp] = make(stamp)
            return grid

        for r in self.recorders:
            r.log_grid_from(once)

    def close(self) -> None:
        """Close every recorder (the first error is raised after all are closed). Each is
        first asked to hand over what it has buffered and to have its file finished
        (``finish``, else ``flush``, if it has one), so the writers finish their files side
        by side: a close waits for the slower writer, not for each in turn."""
        errors: list[BaseException] = []
        if len(self.recorders) > 1:
            for r in self.recorders:
                prepare = getattr(r, "finish", None) or getattr(r, "flush", None)
                try:
                    if prepare is not None:
                        prepare()
                except Exception as exc:  # still close them all (close reports it again)
                    errors.append(exc)
        for r in self.recorders:
            try:
                r.close()
            except Exception as exc:  # close the others before re-raising
                errors.append(exc)
        if errors:
            raise errors[0]


def _pair(name: str, first: Callable[..., None], second: Callable[..., None]
          ) -> Callable[..., None]:
    """``first(...); second(...)`` as one function; the runtime's high-rate calls with
    their arguments spelled out (no argument tuple packed and unpacked per call)."""
    arity = _HOT_ARITY.get(name)
    if arity == 1:

        def one(a: Any) -> None:
            first(a)
            second(a)
        return one
    if arity == 2:

        def two(a: Any, b: Any) -> None:
            first(a, b)
            second(a, b)
        return two

    def fan_out(*args: Any) -> None:
        first(*args)
        second(*args)
    return fan_out


_HOT_ARITY = {"log_odometry": 1, "log_command": 2, "log_scan": 2, "log_scalars": 1}


def _plain_clock(recorder: Any) -> bool:
    """Does ``recorder.set_time`` only store ``_t`` and ``_step``? (the class defining it says
    ``PLAIN_SET_TIME = True``; a subclass or an instance replacing it is called as usual)"""
    if "set_time" in getattr(recorder, "__dict__", {}):
        return False
    for klass in type(recorder).__mro__:
        if "set_time" in vars(klass):
            return bool(vars(klass).get("PLAIN_SET_TIME", False))
    return False


def _clock_setter(recorders: list[Any]) -> Callable[[float, int], None]:
    """``set_time`` for recorders whose class sets ``PLAIN_SET_TIME = True``: a promise that
    its ``set_time(t, step)`` is exactly ``self._t = t; self._step = step``, so one function
    writes them all (it runs at every tick of the loop: one call, not one per recorder)."""
    if len(recorders) == 2:  # Rerun and MCAP
        a, b = recorders

        def pair(t: float, step: int) -> None:
            a._t = t
            a._step = step
            b._t = t
            b._step = step
        return pair

    def every(t: float, step: int) -> None:
        for r in recorders:
            r._t = t
            r._step = step
    return every


class StagedRecorder:
    """A recorder writing its files under temporary names, moved to their final names by
    ``close()``; ``discard()`` closes it and deletes them instead (the run failed, so the
    files of an earlier run in the same directory stay as they were)."""

    def __init__(self, recorder: Recorder, files: list[tuple[Path, Path]]) -> None:
        self.recorder = recorder
        self.files = list(files)  # (staged, final)
        self.closed = False

    def __getattr__(self, name: str) -> Any:
        # begin / set_time / log_*: bind the inner recorder's method once, then it is a
        # plain attribute (no indirection per event).
        if name != "begin" and name != "set_time" and not name.startswith("log_"):
            raise AttributeError(name)
        method = getattr(self.recorder, name)
        setattr(self, name, method)
        return method

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self.recorder.close()
        except BaseException:
            for staged, _ in self.files:
                discard(staged)
            raise
        for staged, final in self.files:
            if staged.exists():
                commit(staged, final)

    def discard(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self.recorder.close()
        finally:
            for staged, _ in self.files:
                discard(staged)
