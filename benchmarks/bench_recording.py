"""What the recorders cost on a synthetic 20 s run stream and inside a real run.

Stream: truth and odometry at 100 Hz, 812-beam scans at 15 Hz, commands (with a 25-arrow
DS field) at 60 Hz, 600x200 grids and plans with 500-edge trees at 4 Hz. Messages are
built before timing, so the loop measures the recorders. Each recorder's cost is printed
as wall time, as a multiple of the same loop with a NullRecorder, and as a fraction of a
20 s run at 20x real time (1 s of wall time: the budget is 10% of that).

    python benchmarks/bench_recording.py [--duration 20] [--repeats 3] [--real SCENARIO]
                                         [--real-duration 20]

The real-run table is the measurement that matters: scenarios/straightaway.yaml for 20 s
of sim, recorders off and on in the same process (best of ``--repeats`` each), with the
time spent inside the recorders (opening them included), the slowdown against recorders
off, and the MB of each file per simulated second; "current" is the default (viewer rates),
"full rate" records every sample (``record: {full_rate: true}``). ``--baseline REV``
(default: main before issue 17's viewer work) loads that revision's recorders from git and
measures them alongside, so the speed-up is measured on the same machine at the same time.
The on-off wall difference also holds the runtime's own work for recording (building grid
messages) and is noisy on a shared machine; the time inside is the recorders' own cost.
"""

from __future__ import annotations

import argparse
import gc
import subprocess
import sys
import tempfile
import time
import types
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

ROOT = Path(__file__).resolve().parents[1]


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
    gc.collect()  # start every repeat with the same garbage-collector state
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


RecorderSet = Callable[[Path], Recorder]


def recorder_sets(rev: str) -> dict[str, dict[str, RecorderSet]]:
    """{"current": ..., "baseline": ...}: each maps rerun/mcap/both to a factory of
    recorders writing into a directory. The baseline's recorder modules are read from git
    revision ``rev`` and loaded next to the current ones (same process, same inputs)."""
    from sbamp_twin.recording.base import MultiRecorder
    from sbamp_twin.recording.mcap import McapRecorder
    from sbamp_twin.recording.rerun import RerunRecorder

    def sets(rerun_cls: type, mcap_cls: type, **kw: object) -> dict[str, RecorderSet]:
        return {
            "rerun": lambda d: rerun_cls(d / "recording.rrd", **kw),
            "mcap": lambda d: mcap_cls(d / "run.mcap", **kw),
            "both": lambda d: MultiRecorder(
                [rerun_cls(d / "recording.rrd", **kw), mcap_cls(d / "run.mcap", **kw)]
            ),
        }

    out = {
        "current": sets(RerunRecorder, McapRecorder),
        "full rate": sets(RerunRecorder, McapRecorder, full_rate=True),
    }
    if rev:
        classes = []
        for name, cls in (("rerun", "RerunRecorder"), ("mcap", "McapRecorder")):
            src = subprocess.run(
                ["git", "-C", str(ROOT), "show", f"{rev}:sbamp_twin/recording/{name}.py"],
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            module = types.ModuleType(f"_baseline_{name}")
            sys.modules[module.__name__] = module  # dataclasses look their module up
            exec(compile(src, f"{rev}:{name}.py", "exec"), module.__dict__)
            classes.append(getattr(module, cls))
        out["baseline"] = sets(*classes)
    return out


def real_run(scenario_path: str, duration: float, repeats: int, both: dict[str, RecorderSet]):
    """The same scenario run with recorders off and on (each recorder set), alternately,
    in this process. Returns {label: (best wall s, time inside the recorders in that run,
    MB of recording.rrd, MB of run.mcap)}.
    """
    import sbamp_twin.recording.factory as factory
    from sbamp_twin.runtime.sim_runner import run_scenario
    from sbamp_twin.scenario import load_scenario

    sc = load_scenario(scenario_path).with_overrides(duration_s=duration, stop_at_end=False)
    original = factory.open_recorders
    results: dict[str, list[tuple[float, ...]]] = {"off": [], **{k: [] for k in both}}
    try:
        for _ in range(repeats):
            for label in results:
                timed: list[TimedRecorder] = []
                if label != "off":
                    make = both[label]

                    def open_timed(out_dir: Path, *, _make=make, _timed=timed, **_: object):
                        t_open = time.perf_counter()
                        rec = TimedRecorder(_make(Path(out_dir)))
                        rec.seconds = time.perf_counter() - t_open  # opening files counts
                        _timed.append(rec)
                        return rec

                    factory.open_recorders = open_timed  # type: ignore[assignment]
                with tempfile.TemporaryDirectory() as d:
                    gc.collect()
                    t0 = time.perf_counter()
                    run_scenario(sc, Path(d), record=label != "off")
                    wall = time.perf_counter() - t0
                    mb = [
                        (Path(d) / f).stat().st_size / 1e6 if (Path(d) / f).exists() else 0.0
                        for f in ("recording.rrd", "run.mcap")
                    ]
                factory.open_recorders = original
                results[label].append((wall, timed[0].seconds if timed else 0.0, *mb))
    finally:
        factory.open_recorders = original
    return {k: min(v) for k, v in results.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--real",
        default=str(ROOT / "scenarios" / "straightaway.yaml"),
        help="scenario of the real-run measurement ('' to skip)",
    )
    ap.add_argument("--real-duration", type=float, default=20.0)
    ap.add_argument(
        "--baseline",
        default="054a72e",
        help="git revision whose recorders are measured alongside ('' for none)",
    )
    args = ap.parse_args()

    # Import the libraries (~0.3 s for rerun) before timing: once per process, not per run.
    t0 = time.perf_counter()
    from sbamp_twin.ros.convert import ros2_typestore

    sets = recorder_sets(args.baseline)
    ros2_typestore()
    print(f"one-off per process: imports and typestore {time.perf_counter() - t0:.2f} s")
    stream = build_stream(args.duration, np.random.default_rng(0))
    n_calls = sum(len(c) for _, _, c in stream)
    print(f"synthetic stream: {args.duration:.0f} s sim, {n_calls} recorder calls")
    base = best_of(lambda d: NullRecorder(), stream, args.repeats)
    budget = args.duration / 20.0  # wall time of this run at 20x real time
    print(
        f"{'recorder':<20}{'wall s':>9}{'x null':>9}{'cost s':>9}{'of 20x run':>12}{'speed-up':>10}"
    )
    print(f"{'null':<20}{base:9.3f}{1.0:9.1f}{0.0:9.3f}{0.0:12.1%}")
    costs: dict[tuple[str, str], float] = {}
    for which in ("rerun", "mcap", "both"):
        for version in sorted(sets, key=lambda v: v != "baseline"):
            wall = best_of(sets[version][which], stream, args.repeats)
            cost = costs[version, which] = wall - base
            gain = ""
            if version == "current" and ("baseline", which) in costs:
                gain = f"{costs['baseline', which] / cost:9.1f}x"
            print(
                f"{which + ' ' + version:<20}{wall:9.3f}{wall / base:9.1f}{cost:9.3f}"
                f"{cost / budget:12.1%}{gain:>10}"
            )
    if not args.real:
        return
    res = real_run(
        args.real, args.real_duration, args.repeats, {k: v["both"] for k, v in sets.items()}
    )
    off = res["off"][0]
    print(
        f"\nreal run {Path(args.real).name}, {args.real_duration:.0f} s sim, both recorders, "
        f"best of {args.repeats}: wall with recorders off {off:.2f} s"
    )
    print(
        f"{'recorders':<12}{'wall s':>8}{'on-off s':>10}{'slower':>8}{'inside s':>10}"
        f"{'inside/off':>12}{'rrd MB/s':>10}{'mcap MB/s':>11}{'sum MB/s':>10}"
    )
    for version in sets:
        wall, inside, rrd_mb, mcap_mb = res[version]
        per_s = 1.0 / args.real_duration
        print(
            f"{version:<12}{wall:8.2f}{wall - off:10.3f}{(wall - off) / off:8.1%}{inside:10.3f}"
            f"{inside / off:12.1%}{rrd_mb * per_s:10.3f}{mcap_mb * per_s:11.3f}"
            f"{(rrd_mb + mcap_mb) * per_s:10.3f}"
        )
    print("budget (issue 14): recording <= 10% of a run's wall time, <= 0.15 MB per sim s")
    if "baseline" in res:
        print(
            f"time inside the recorders: {res['baseline'][1] / res['current'][1]:.1f}x less "
            "than the baseline's"
        )


if __name__ == "__main__":
    main()
