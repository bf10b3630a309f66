"""Issue 14's numbers in one run, each as a ratio against a baseline measured in the same run.

1. The physics step on big maps (a generated 3,928-box ring and a 3,991-box race map,
   walls culled) against the built-in straightaway (``bench_sim.print_step_costs``).
2. The lidar per scan against f1tenth_gym's ScanSimulator2D on the same maps and poses
   (``bench_sim.print_lidar_vs_gym``; f1tenth_gym only if importable).
3. A first ``sbamp-twin run`` after installing a wheel of this tree (kernels compiled at
   build time, sbamp_twin/kernel_cache.py) and a source checkout's compiling first run,
   against a warm one (``--no-start`` skips it).
4. The SBAMP closed loop on every built-in track and on a generated race map
   (``race_map.py``), recorders off, one core, against the bare physics replaying the
   run's own commands (the stack's share is the rest).
5. Both arms on ``--scenario`` with the recorders off and on against the physics-only world,
   and the recordings' cost (``bench_recording.recording_cost`` when present).
6. A cProfile of an SBAMP run.

Each configuration is timed ``--repeat`` times and the best run is printed (the machines are
shared: the best run is the one least disturbed by others). The one-off start-up of a
process (imports, loading the compiled numba kernels from their cache) is timed apart, on a
short warm-up run per arm, so the tables show the steady state of the loop.

    python benchmarks/bench_stack.py [--duration 20] [--repeat 3] [--scenario ...yaml]
"""

from __future__ import annotations

import argparse
import cProfile
import math
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from bench_recording import BUDGET_MB_PER_S, BUDGET_WALL, in_run_share, recording_cost
from bench_recording import DEFAULT_DURATION as RECORDING_DURATION
from bench_recording import TRACKS as RECORDING_TRACKS
from bench_sim import generated_maps, print_lidar_vs_gym, print_step_costs
from race_map import race_map

from sbamp_twin.messages import DriveCommand
from sbamp_twin.runtime.sim_runner import SimRun, run_scenario
from sbamp_twin.scenario import _validate, load_scenario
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


BUILT_IN_TRACKS = ("corridor_5x2", "straightaway", "indoor_loop", "office_floor",
                   "race_circuit")


def track_scenario(track: str | Path, duration: float, arm: str = "sbamp"):
    """A plain drive of ``track`` (no disturbances, recorders off, 1 m/s)."""
    return _validate({"name": f"bench_{Path(str(track)).stem}", "track": str(track),
                      "arm": arm, "duration_s": duration, "stop_at_end": False,
                      "record": {"rerun": False, "mcap": False}}, "bench_stack")


def stack_vs_physics(track: str | Path, duration: float, repeat: int) -> dict[str, float]:
    """Loop seconds of the whole SBAMP stack on ``track`` (recorders off), and of the bare
    physics replaying that run's own commands at the same ticks (same world, same contacts,
    nothing else): the stack's share is the difference. Best of ``repeat`` each."""
    sc = track_scenario(track, duration)
    best_stack, best_phys, walls = math.inf, math.inf, 0
    for _ in range(repeat):
        run = SimRun(sc)
        commands: list[tuple[int, DriveCommand]] = []
        apply = run.world.apply

        def recording_apply(cmd: DriveCommand, _apply=apply, _run=run,
                            _log=commands) -> None:
            _log.append((_run.world.step_count, cmd))
            _apply(cmd)

        run.world.apply = recording_apply  # type: ignore[method-assign]
        start = run.world.pose()
        metrics = run.run()
        best_stack = min(best_stack, metrics["wall_time_s"])
        walls = len(run.track.walls)
        world = run.world
        world.apply = apply  # type: ignore[method-assign]
        world.reset(start)
        t0 = time.perf_counter()
        done = world.step_count
        end = done + metrics["sim_steps"]
        for tick, cmd in commands:
            if tick > done:
                world.step(tick - done)
                done = tick
            world.apply(cmd)
        if end > done:
            world.step(end - done)
        best_phys = min(best_phys, time.perf_counter() - t0)
    return {"walls": walls, "stack_s": best_stack, "physics_s": best_phys,
            "sim_s": metrics["duration_s"]}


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


def _wheel(tmp: Path) -> Path:
    """A wheel of this tree, built as ``pip install .`` builds it (offline here: with the
    environment's packages)."""
    src, dist = tmp / "src", tmp / "dist"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    for name in ("sbamp_twin", "models", "scenarios", "build_support"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md", "setup.py", "MANIFEST.in"):
        shutil.copy2(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "--no-index", "-q", "-w", str(dist), str(src)], env=_clean_env(),
                   check=True, capture_output=True)
    (wheel,) = dist.glob("*.whl")
    return wheel


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
    return {**env, **extra}


def first_run(scenario_path: Path, duration: float = 2.0, repeat: int = 3) -> dict[str, float]:
    """Wall seconds of ``sbamp-twin run`` (fresh processes, --no-record), best of ``repeat``
    fresh installs: the first run after installing a wheel of this tree into a new venv (its
    kernels compiled at build time), a first run with an empty ``NUMBA_CACHE_DIR`` (numba
    seeds it from the wheel's cache, as for a read-only site-packages), a warm run; and once,
    a source checkout's first run (an empty numba cache: every kernel compiles)."""
    runs: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        wheel = _wheel(tmp)

        def timed(label: str, python: Path | str, **env: str) -> None:
            cmd = [str(python), "-m", "sbamp_twin.cli", "run", str(scenario_path), "--out",
                   str(tmp / "run"), "--duration", str(duration), "--no-record"]
            t0 = time.perf_counter()
            subprocess.run(cmd, env=_clean_env(**env), cwd=tmp, check=True, capture_output=True)
            runs.setdefault(label, []).append(time.perf_counter() - t0)

        for i in range(repeat):
            venv = tmp / f"venv{i}"
            subprocess.run([sys.executable, "-m", "venv", "--system-site-packages",
                            "--without-pip", str(venv)], check=True)
            python = venv / "bin" / "python"
            subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install",
                            "-q", "--no-deps", "--no-index", str(wheel)], env=_clean_env(),
                           check=True, capture_output=True)
            timed("wheel: first run after pip install", python)
            timed("wheel: empty NUMBA_CACHE_DIR (seeded)", python,
                  NUMBA_CACHE_DIR=str(tmp / f"user-cache{i}"))
            timed("warm", python)
        # the copy the wheel was built from: a tree's own __pycache__ would seed the cache
        timed("source checkout: empty cache (compiles)", sys.executable,
              PYTHONPATH=str(tmp / "src"), NUMBA_CACHE_DIR=str(tmp / "jit-cache"))
    return {label: min(walls) for label, walls in runs.items()}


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
    ap.add_argument("--race-r0", type=float, default=34.0,
                    help="mean radius of the generated race map (34 m: ~4,000 wall boxes)")
    ap.add_argument("--start", action=argparse.BooleanOptionalAction, default=True,
                    help="time a first run after install (empty numba cache) vs a warm one")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} (2 cores, shared)")
    print("\nthe physics step on big maps (walls culled: only the walls near the car are in "
          "the physics), thread CPU time, best of 7, interleaved (goal <= 1.3x):")
    print_step_costs()
    print("\nthe lidar against f1tenth_gym's ScanSimulator2D at the same poses (goal: ours / "
          "gym <= 1; f1tenth_gym from F1TENTH_GYM_LASER_MODELS=<checkout>/gym/f110_gym/envs):")
    with tempfile.TemporaryDirectory() as tmp:
        print_lidar_vs_gym(generated_maps(Path(tmp)))
    if args.start:
        start = first_run(args.scenario)
        warm = start.pop("warm")
        print(f"\nfirst sbamp-twin run (2 s of sim, --no-record, fresh processes, best of 3 "
              f"fresh installs) vs a warm one ({warm:.1f} s):")
        for i, (name, wall) in enumerate(start.items()):
            goal = "  (goal <= 1.5x)" if i == 0 else ""
            print(f"  {name:<42}{wall:>6.1f} s{wall / warm:>7.2f}x{goal}")
        print()
    print(f"\nSBAMP on every built-in track and a generated {args.race_r0:.0f} m race map, "
          f"{args.duration:.0f} s, recorders off, one core, best of {args.repeat} (physics "
          "only = the same world replaying the run's own commands):")
    print(f"{'track':<16}{'walls':>7}{'physics only':>14}{'whole stack':>13}{'stack share':>13}"
          f"{'>= 30x':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        tracks: list[str | Path] = [*BUILT_IN_TRACKS, race_map(Path(tmp) / "race",
                                                                 r0=args.race_r0)]
        for tr in tracks:
            row = stack_vs_physics(tr, args.duration, args.repeat)
            rtf_p, rtf_s = row["sim_s"] / row["physics_s"], row["sim_s"] / row["stack_s"]
            share = 1.0 - row["physics_s"] / row["stack_s"]
            name = Path(str(tr)).stem
            print(f"{name:<16}{row['walls']:>7.0f}{rtf_p:>13.1f}x{rtf_s:>12.1f}x{share:>12.0%}"
                  f"{'missed' if rtf_s < 30 else 'met':>8}")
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
        rtf = stack_rtf(args.scenario, arm, args.duration, False, args.repeat)
        print(f"{arm + ', recorders off':<42}{rtf:>18.1f}{rtf / base:>17.2f}")
    rec_repeats = max(args.repeat, 3)
    print(f"\nrecording (both recorders, default rates; bench_recording.py: one fresh process "
          f"per run, {rec_repeats} interleaved rounds): more wall time and main-thread CPU than "
          f"recorders off in the same round, median (least..most); the recorders' own calls "
          f"as a share of a recorded run's main thread (steady under load); MB per simulated "
          f"second (goals <= {BUDGET_WALL:.0%}, <= {BUDGET_MB_PER_S} MB/s):")
    print(f"{'scenario':<14}{'sim s':>6}{'off s':>7}{'both, wall':>26}{'main thread':>26}"
          f"{'own calls':>11}{'rrd MB/s':>10}{'mcap MB/s':>11}{'sum MB/s':>10}{'metrics':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for name, make in RECORDING_TRACKS.items():
            sim_s = max(args.duration, RECORDING_DURATION[name])
            path = make(Path(tmp))
            r = recording_cost(path, sim_s, repeats=rec_repeats, configs=("both",))
            own = in_run_share(path, sim_s, rec_repeats)
            spread = [f"{r[k]:+.1%} ({r[k + '_min']:+.1%}..{r[k + '_max']:+.1%})"
                      for k in ("both_wall", "both_main")]
            print(f"{name:<14}{r['sim_s']:6.0f}{r['off_wall_s']:7.2f}{spread[0]:>26}"
                  f"{spread[1]:>26}{own['share']:11.1%}{r['rrd_mb_per_s']:10.3f}"
                  f"{r['mcap_mb_per_s']:11.3f}"
                  f"{r['mb_per_s']:10.3f}{'same' if r['metrics_equal'] else 'DIFFER':>9}")
    if args.profile:
        print("\nwhere the time of an SBAMP run goes (cProfile, cumulative):")
        profile(args.scenario, args.duration, args.profile)


if __name__ == "__main__":
    main()
