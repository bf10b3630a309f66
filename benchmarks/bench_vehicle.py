"""Fidelity and cost of the car model: the twin next to an independent single-track Pacejka
model with the same profile (sbamp_twin/sim/single_track.py), and the physics step cost
against the previous car model (MuJoCo tyre friction + rear wheel-speed servos, loaded
from git).

    python benchmarks/bench_vehicle.py [--profile forzaeth_nuc2] [--baseline-rev REV]

Prints: steady-state cornering (delta 0.05-0.4 rad x 1-7 m/s: yaw rate of both and the
error where the reference settles), step steer at 3 and 5 m/s, 0 -> 5 m/s launch, 5 -> 0
braking, the g-g limit, and the physics step cost (best of 5 x 2000 steps) on the built-in
tracks.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sbamp_twin.messages import DriveCommand, Pose2D  # noqa: E402
from sbamp_twin.sim.single_track import params_from_profile, simulate, steady_state  # noqa: E402
from sbamp_twin.sim.tracks import load_track  # noqa: E402
from sbamp_twin.sim.world import World, WorldConfig  # noqa: E402

FLOOR = ROOT / "tests" / "fixtures" / "open_floor.xml"
STRAIGHT = ROOT / "tests" / "fixtures" / "straight_40m.xml"


def cornering(world: World, p: np.ndarray) -> float:
    print("\n== steady-state cornering (6 s at constant commands): yaw rate r (rad/s)")
    print(f"{'v m/s':>6} {'delta':>6} {'twin r':>8} {'ref r':>8} {'error':>8}  a_y twin")
    worst, ay_max = 0.0, 0.0
    for v in (1.0, 3.0, 5.0, 7.0):
        for d in (0.05, 0.1, 0.2, 0.3, 0.4):
            world.reset(Pose2D(0.0, 0.0, 0.0))
            world.apply(DriveCommand(0.0, v, d))
            world.step(6000)
            tw = world.twist()
            ref, settled = steady_state(p, v, d)
            ay_max = max(ay_max, abs(tw.vx * tw.omega))
            if settled:
                err = (tw.omega - ref[5]) / ref[5]
                worst = max(worst, abs(err))
                note = f"{100 * err:+7.1f}%"
            else:
                note = "  (ref unsettled)"
            ay = tw.vx * tw.omega
            print(f"{v:6.1f} {d:6.2f} {tw.omega:8.3f} {ref[5]:8.3f} {note:>8}  {ay:5.2f}")
    print(f"worst |error| where the reference settles: {100 * worst:.1f}%")
    return ay_max


def step_steer(world: World, p: np.ndarray) -> None:
    print("\n== step steer to 0.1 rad (after the 3.2 rad/s rate limit and the servo lag)")
    for v in (3.0, 5.0):
        world.reset(Pose2D(0.0, 0.0, 0.0))
        world.apply(DriveCommand(0.0, v, 0.0))
        world.step(3000)
        world.apply(DriveCommand(world.time, v, 0.1))
        twin = []
        for _ in range(150):
            world.step(10)
            twin.append(world.twist().omega)
        n, d, ramp = 1500, 0.0, np.empty(1500)
        for k in range(n):
            d = min(0.1, d + world.config.max_steer_rate * world.config.physics_dt)
            ramp[k] = d
        ref = simulate(p, np.full(n, v), ramp, 0.001, np.array([0, 0, 0, v, 0, 0, 0.0]))
        rr = ref[10::10, 5]
        tw = np.asarray(twin)
        rise_t = 0.01 * (1 + int(np.argmax(tw >= 0.9 * tw[-1])))
        rise_r = 0.01 * (1 + int(np.argmax(rr >= 0.9 * rr[-1])))
        print(f"v {v:.0f} m/s: final r twin {tw[-1]:.3f} ref {rr[-1]:.3f}; 90% rise twin "
              f"{rise_t:.2f} s ref {rise_r:.2f} s; max |r error| {np.max(np.abs(tw - rr)):.3f} "
              f"rad/s ({100 * np.max(np.abs(tw - rr)) / rr.max():.1f}% of the peak)")


def launch_and_brake(world: World, p: np.ndarray) -> tuple[float, float]:
    print("\n== launch 0 -> 5 m/s and braking 5 -> 0 m/s at full command")
    world.reset(Pose2D(-4.0, 0.0, 0.0))
    world.step(50)
    world.apply(DriveCommand(world.time, 20.0, 0.0))
    t0, t5, fz_min = world.time, None, math.inf
    for _ in range(3000):
        world.step()
        fz_min = min(fz_min, float(world.vehicle.tyre_forces()["fz"].min()))
        if t5 is None and world.speed >= 5.0:
            t5 = world.time - t0
    n = 3000
    ref = simulate(p, np.full(n, 20.0), np.zeros(n), 0.001, np.zeros(7))
    r5 = 0.001 * int(np.argmax(ref[:, 3] >= 5.0))
    print(f"launch: twin {t5:.3f} s, ref {r5:.3f} s, profile limit {5 / p[23]:.3f} s; "
          f"lowest tyre load {fz_min:.1f} N")
    world.reset(Pose2D(-4.0, 0.0, 0.0))
    world.apply(DriveCommand(0.0, 5.0, 0.0))
    world.step(3000)
    x0, v0 = world.pose().x, world.speed
    world.apply(DriveCommand(world.time, 0.0, 0.0))
    t0, fz_min = world.time, math.inf
    for _ in range(3000):
        world.step()
        fz_min = min(fz_min, float(world.vehicle.tyre_forces()["fz"].min()))
        if world.speed < 0.01:
            break
    dist, t_stop = world.pose().x - x0, world.time - t0
    # the reference sees the same ramped set point as the twin (WorldConfig.max_accel)
    ramp = np.maximum(0.0, 5.0 - world.config.max_accel * 0.001 * np.arange(1, 3001))
    ref = simulate(p, ramp, np.zeros(3000), 0.001, np.array([0, 0, 0, 5.0, 0, 0, 0]))
    k = int(np.argmax(ref[:, 3] < 0.01))
    limit = v0**2 / (2 * p[24])
    print(f"braking: twin {dist:.3f} m in {t_stop:.3f} s, ref {ref[k, 0]:.3f} m in "
          f"{0.001 * k:.3f} s, profile limit {limit:.3f} m ({100 * (dist / limit - 1):+.1f}%); "
          f"lowest tyre load {fz_min:.1f} N")
    return 5.0 / t5, v0 / t_stop


def baseline_world_class(rev: str) -> tuple[type, Path]:
    """World and car MJCF of ``rev`` (the model before the tyre model), from git."""
    tmp = Path(tempfile.mkdtemp(prefix="bench_vehicle_"))
    for src, dst in (("sbamp_twin/sim/world.py", "baseline_world.py"),
                     ("models/roboracer.xml", "roboracer.xml")):
        text = subprocess.run(["git", "show", f"{rev}:{src}"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout
        (tmp / dst).write_text(text)
    spec = importlib.util.spec_from_file_location("baseline_world", tmp / "baseline_world.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["baseline_world"] = module
    spec.loader.exec_module(module)
    return module, tmp / "roboracer.xml"


def step_cost(rev: str) -> None:
    print(f"\n== physics step cost (us per step, best of 5 x 2000 steps at 3 m/s); "
          f"baseline = {rev}")
    module, xml = baseline_world_class(rev)
    print(f"{'track':>14} {'baseline':>9} {'now':>7} {'ratio':>6}")
    for name in ("straightaway", "indoor_loop"):
        track = load_track(name)
        worlds = {"baseline": module.World(track.xml_path, module.WorldConfig(car_xml=xml)),
                  "now": World(track.xml_path)}
        best = {k: math.inf for k in worlds}
        for _ in range(5):
            for key, w in worlds.items():  # interleaved: same machine state for both
                w.reset(track.default_start)
                w.apply(DriveCommand(0.0, 3.0, 0.0))
                w.step(300)
                t0 = time.perf_counter()
                w.step(2000)
                best[key] = min(best[key], (time.perf_counter() - t0) / 2000)
        print(f"{name:>14} {1e6 * best['baseline']:9.1f} {1e6 * best['now']:7.1f} "
              f"{best['now'] / best['baseline']:6.2f}")


def default_baseline() -> str:
    out = subprocess.run(["git", "log", "-1", "--format=%H", "-S", "drive_rear_left", "--",
                          "models/roboracer.xml"], cwd=ROOT, capture_output=True, text=True)
    commit = out.stdout.strip()
    return f"{commit}~1" if commit else "HEAD"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="forzaeth_nuc2", help="car profile (name or YAML)")
    ap.add_argument("--baseline-rev", default=None,
                    help="git revision of the previous car model (default: the commit "
                         "before the tyre model replaced the wheel-speed servos)")
    args = ap.parse_args()
    world = World(FLOOR, WorldConfig(profile=args.profile))
    p = params_from_profile(world.profile)
    print(f"profile {world.profile.name}: peak lateral acceleration "
          f"{world.profile.peak_lateral_accel():.2f} m/s^2, accel {p[23]} / brake {p[24]} m/s^2")
    ay_max = cornering(world, p)
    step_steer(world, p)
    straight = World(STRAIGHT, WorldConfig(profile=args.profile), start=Pose2D(-4, 0, 0))
    ax, bx = launch_and_brake(straight, p)
    peak = world.profile.peak_lateral_accel()
    print(f"\n== g-g limit: a_y max {ay_max:.2f} m/s^2 (profile peak {peak:.2f}, "
          f"{100 * (ay_max / peak - 1):+.1f}%), mean launch 0-5 {ax:.2f} m/s^2, "
          f"mean braking 5-0 {bx:.2f} m/s^2")
    step_cost(args.baseline_rev or default_baseline())


if __name__ == "__main__":
    main()
