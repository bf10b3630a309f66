"""What the recorders cost on a synthetic 20 s run stream (and on a real run if available).

Stream: truth and odometry at 100 Hz, 812-beam scans at 15 Hz, commands (with a 25-arrow
DS field) at 60 Hz, 600x200 grids and plans with 500-edge trees at 4 Hz. Messages are
built before timing, so the loop measures the recorders. Each recorder's cost is printed
as wall time, as a multiple of the same loop with a NullRecorder, and as a fraction of a
20 s run at 20x real time (1 s of wall time: the budget is 10% of that).

    python benchmarks/bench_recording.py [--duration 20] [--repeats 3] [--real SCENARIO]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sbamp_twin.messages import (
    ControllerState,
    DriveCommand,
    Obstacle,
    OccupancyGrid,
    Odometry,
    PlanResult,
    Pose2D,
    Scan,
    Twist2D,
    Waypoint,
)
from sbamp_twin.messages import Path as PlanPath
from sbamp_twin.params import F1TENTH
from sbamp_twin.recording.base import NullRecorder, Recorder, StaticScene


def scene() -> StaticScene:
    walls = [
        Obstacle("left", "box", Pose2D(15.0, 1.5, 0.0), (15.0, 0.05)),
        Obstacle("right", "box", Pose2D(15.0, -1.5, 0.0), (15.0, 0.05)),
    ]
    line = np.column_stack((np.linspace(0.0, 30.0, 301), np.zeros(301)))
    return StaticScene("bench", walls, line, False, F1TENTH, (-1.0, -5.0, 31.0, 5.0))


def build_stream(duration: float, rng: np.random.Generator) -> list[tuple[float, int, list]]:
    """Per 1 ms tick that has anything to log: (t, step, [(method, args), ...])."""
    grid = np.full((200, 600), -1, dtype=np.int8)
    events: list[tuple[float, int, list]] = []
    for step in range(round(duration * 1000)):
        t = step / 1000.0
        calls: list = []
        pose = Pose2D(1.5 * t, 0.2 * np.sin(t), 0.1 * np.cos(t))
        if step % 10 == 0:
            calls.append(("log_truth", (pose, 1.5, 0.05)))
            calls.append(("log_odometry", (Odometry(t, pose, Twist2D(1.5, 0.0, 0.05)),)))
        if step % 67 == 0:
            r = rng.uniform(0.3, 12.0, 812).astype(np.float32)
            r[rng.random(812) < 0.2] = np.inf
            scan = Scan(t, -2.35619, 4.71239 / 811, 0.05, 25.0, r, scan_time=1 / 15)
            calls.append(("log_scan", (scan, pose.compose(Pose2D(F1TENTH.lidar_x, 0, 0)))))
        if step % 17 == 0:
            state = ControllerState(
                t,
                "sbamp",
                True,
                attractor=np.array([pose.x + 1.0, 0.0]),
                segment=np.array([[pose.x, 0.0], [pose.x + 2.0, 0.0]]),
                lyapunov=1.0 / (1.0 + t),
                field_points=rng.random((25, 2)) + pose.xy,
                field_vectors=rng.standard_normal((25, 2)),
            )
            calls.append(("log_command", (DriveCommand(t, 1.5, 0.05), state)))
        if step % 250 == 0:
            cols = slice(int(t * 20) % 600, int(t * 20) % 600 + 30)
            grid[:, cols] = 0
            grid[rng.integers(0, 200, 40), rng.integers(0, 600, 40)] = 100
            calls.append(("log_grid", (OccupancyGrid(t, 0.05, Pose2D(-1, -5, 0), grid.copy()),)))
            pts = np.column_stack((np.linspace(pose.x, pose.x + 3, 12), np.zeros(12)))
            plan = PlanResult(
                t,
                "solved",
                PlanPath(t, pts),
                pts[-1],
                200,
                500,
                0.02,
                3.0,
                rng.random((500, 2, 2)) * 5 + pose.xy,
            )
            calls.append(("log_plan", (plan,)))
            calls.append(("log_waypoint", (Waypoint(t, pose.x + 3, 0.0, step // 250),)))
            calls.append(("log_scalars", ({"planner/solution_rate": 0.9, "clearance": 0.4},)))
        if calls:
            events.append((t, step, calls))
    return events


def replay(rec: Recorder, stream: list[tuple[float, int, list]]) -> float:
    t0 = time.perf_counter()
    rec.begin(scene())
    for t, step, calls in stream:
        rec.set_time(t, step)
        for name, args in calls:
            getattr(rec, name)(*args)
    rec.close()
    return time.perf_counter() - t0


def best_of(make: Callable[[Path], Recorder], stream: list, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d:
            times.append(replay(make(Path(d)), stream))
    return min(times)


class TimedRecorder:
    """Wraps a recorder and adds up the wall time spent inside its methods."""

    def __init__(self, inner: Recorder) -> None:
        self.inner = inner
        self.seconds = 0.0

    def __getattr__(self, name: str) -> Callable[..., None]:
        method = getattr(self.inner, name)

        def timed(*args: object) -> None:
            t0 = time.perf_counter()
            try:
                method(*args)
            finally:
                self.seconds += time.perf_counter() - t0

        return timed


def real_run(scenario_path: str) -> None:
    """A real `sbamp-twin run`: wall time without recording, with recording, and the time
    spent inside the recorders during the recorded run (the precise share)."""
    try:
        import sbamp_twin.recording.factory as factory
        from sbamp_twin.runtime.sim_runner import run_scenario
        from sbamp_twin.scenario import load_scenario
    except ImportError as exc:
        print(f"real run: runtime not importable ({exc}); skipped")
        return
    sc = load_scenario(scenario_path)
    timed: list[TimedRecorder] = []
    original = factory.open_recorders

    def open_timed(*args: object, **kwargs: object) -> Recorder:
        timed.append(TimedRecorder(original(*args, **kwargs)))  # type: ignore[arg-type]
        return timed[-1]  # type: ignore[return-value]

    walls = {}
    factory.open_recorders = open_timed  # type: ignore[assignment]
    try:
        for record in (False, True):
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                run_scenario(sc, Path(d), record=record)
                walls[record] = time.perf_counter() - t0
    finally:
        factory.open_recorders = original
    inside = timed[-1].seconds if timed else float("nan")
    print(
        f"real run {scenario_path}: {sc.duration_s:.0f} s sim; wall without recording "
        f"{walls[False]:.2f} s, with {walls[True]:.2f} s; time inside the recorders "
        f"{inside:.3f} s = {inside / walls[True]:.1%} of the recorded run"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--real", default="", help="also time a real run of this scenario")
    args = ap.parse_args()

    # Import the libraries (about 1 s for rerun) before timing: once per process, not per run.
    from sbamp_twin.hardware.convert import ros2_typestore
    from sbamp_twin.recording.mcap import McapRecorder
    from sbamp_twin.recording.rerun import RerunRecorder

    ros2_typestore()
    stream = build_stream(args.duration, np.random.default_rng(0))
    n_calls = sum(len(c) for _, _, c in stream)
    print(f"synthetic stream: {args.duration:.0f} s sim, {n_calls} recorder calls")
    base = best_of(lambda d: NullRecorder(), stream, args.repeats)
    budget = args.duration / 20.0  # wall time of this run at 20x real time
    print(f"{'recorder':<10}{'wall s':>9}{'x null':>9}{'cost s':>9}{'of 20x run':>12}")
    print(f"{'null':<10}{base:9.3f}{1.0:9.1f}{0.0:9.3f}{0.0:12.1%}")
    for name, make in (
        ("rerun", lambda d: RerunRecorder(d / "recording.rrd")),
        ("mcap", lambda d: McapRecorder(d / "run.mcap")),
        (
            "both",
            lambda d: __import__("sbamp_twin.recording.factory", fromlist=["x"]).open_recorders(d),
        ),
    ):
        wall = best_of(make, stream, args.repeats)
        cost = wall - base
        print(f"{name:<10}{wall:9.3f}{wall / base:9.1f}{cost:9.3f}{cost / budget:12.1%}")
    if args.real:
        real_run(args.real)


if __name__ == "__main__":
    main()
