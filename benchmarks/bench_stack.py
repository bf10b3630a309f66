"""The whole closed loop: physics, lidar, grid, planner, controller, metrics.

Prints the real-time factor (sim seconds per wall second, one core) of both arms with the
recorders off and on, next to the bare physics-only world measured in the same run, and a
profile of where the time of an SBAMP run goes.

Each configuration is timed ``--repeat`` times and the best run is printed (the machines are
shared: the best run is the one least disturbed by others). The one-off start-up of a
process (imports, loading the compiled numba kernels from their cache) is timed apart, on a
short warm-up run per arm, so the table shows the steady state of the loop.

    python benchmarks/bench_stack.py [--duration 20] [--repeat 3] [--scenario ...yaml]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from sbamp_twin.messages import DriveCommand
from sbamp_twin.runtime.sim_runner import SimRun, run_scenario
from sbamp_twin.scenario import load_scenario
from sbamp_twin.sim.tracks import load_track
from sbamp_twin.sim.world import World

ROOT = Path(__file__).resolve().parents[1]


def physics_only(track: str, duration: float, repeat: int = 1) -> float:
    """RTF of the bare world driving at 1 m/s: the ceiling for any stack (best of runs)."""
    best = 0.0
    for _ in range(repeat):
        world = World(load_track(track).xml_path)
        world.reset(load_track(track).default_start)
        world.apply(DriveCommand(0.0, 1.0, 0.0))
        n = round(duration / world.config.physics_dt)
        t0 = time.perf_counter()
        for _ in range(n // 10):
            world.step(10)
        best = max(best, duration / (time.perf_counter() - t0))
    return best


def stack_rtf(scenario_path: Path, arm: str, duration: float, record: bool,
              repeat: int = 1) -> float:
    """RTF of the whole loop (best of ``repeat`` runs)."""
    sc = load_scenario(scenario_path).with_overrides(arm=arm, duration_s=duration,
                                                     stop_at_end=False)
    best = 0.0
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = run_scenario(sc, Path(tmp) if record else None, record=record)
            wall = time.perf_counter() - t0
        best = max(best, res.metrics["duration_s"] / wall)
    return best


def warm_up(scenario_path: Path) -> float:
    """Wall seconds of a 1 s run of each arm: imports and numba cache loads, paid once."""
    t0 = time.perf_counter()
    for arm in ("sbamp", "rrt_pure_pursuit"):
        sc = load_scenario(scenario_path).with_overrides(arm=arm, duration_s=1.0,
                                                         stop_at_end=False)
        run_scenario(sc, None)
    return time.perf_counter() - t0


def profile(scenario_path: Path, duration: float, top: int) -> None:
    sc = load_scenario(scenario_path).with_overrides(arm="sbamp", duration_s=duration,
                                                     stop_at_end=False)
    run = SimRun(sc)
    prof = cProfile.Profile()
    prof.enable()
    run.run()
    prof.disable()
    stats = pstats.Stats(prof)
    stats.sort_stats("cumulative").print_stats(top)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "straightaway.yaml")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=3, help="runs per configuration (best)")
    ap.add_argument("--profile", type=int, default=25, help="rows of the profile (0: none)")
    args = ap.parse_args()
    track = load_scenario(args.scenario).track
    startup = warm_up(args.scenario)
    base = physics_only(track, args.duration, args.repeat)
    print(f"scenario {args.scenario.name}, {args.duration:.0f} s of sim time, one core, "
          f"best of {args.repeat}")
    print(f"one-off start-up (a first 1 s run of each arm: lazy imports, numba cache loads): "
          f"{startup:.2f} s\n")
    print(f"{'configuration':<42}{'RTF (x real time)':>18}{'vs physics only':>17}")
    print(f"{'physics only (world.step, 1 kHz)':<42}{base:>18.1f}{1.0:>17.2f}")
    for arm in ("sbamp", "rrt_pure_pursuit"):
        for record in (False, True):
            rtf = stack_rtf(args.scenario, arm, args.duration, record, args.repeat)
            label = f"{arm}, recorders {'on' if record else 'off'}"
            print(f"{label:<42}{rtf:>18.1f}{rtf / base:>17.2f}")
    if args.profile:
        print("\nwhere the time of an SBAMP run goes (cProfile, cumulative):")
        profile(args.scenario, args.duration, args.profile)


if __name__ == "__main__":
    main()
