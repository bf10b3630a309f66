"""The whole closed loop: physics, lidar, grid, planner, controller, metrics.

Prints the real-time factor (sim seconds per wall second, one core) of both arms with the
recorders off and on, next to the bare physics-only world measured in the same run, and a
profile of where the time of an SBAMP run goes.

    python benchmarks/bench_stack.py [--duration 20] [--scenario scenarios/straightaway.yaml]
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


def physics_only(track: str, duration: float) -> float:
    """RTF of the bare world driving at 1 m/s: the ceiling for any stack."""
    world = World(load_track(track).xml_path)
    world.reset(load_track(track).default_start)
    world.apply(DriveCommand(0.0, 1.0, 0.0))
    n = round(duration / world.config.physics_dt)
    t0 = time.perf_counter()
    for _ in range(n // 10):
        world.step(10)
    return duration / (time.perf_counter() - t0)


def stack_rtf(scenario_path: Path, arm: str, duration: float, record: bool) -> float:
    sc = load_scenario(scenario_path).with_overrides(arm=arm, duration_s=duration,
                                                     stop_at_end=False)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_scenario(sc, Path(tmp) if record else None, record=record)
        wall = time.perf_counter() - t0
    return res.metrics["duration_s"] / wall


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
    ap.add_argument("--profile", type=int, default=25, help="rows of the profile (0: none)")
    args = ap.parse_args()
    track = load_scenario(args.scenario).track
    base = physics_only(track, args.duration)
    print(f"scenario {args.scenario.name}, {args.duration:.0f} s of sim time, one core\n")
    print(f"{'configuration':<42}{'RTF (x real time)':>18}{'vs physics only':>17}")
    print(f"{'physics only (world.step, 1 kHz)':<42}{base:>18.1f}{1.0:>17.2f}")
    for arm in ("sbamp", "rrt_pure_pursuit"):
        for record in (False, True):
            rtf = stack_rtf(args.scenario, arm, args.duration, record)
            label = f"{arm}, recorders {'on' if record else 'off'}"
            print(f"{label:<42}{rtf:>18.1f}{rtf / base:>17.2f}")
    if args.profile:
        print("\nwhere the time of an SBAMP run goes (cProfile, cumulative):")
        profile(args.scenario, args.duration, args.profile)


if __name__ == "__main__":
    main()
