"""Benchmark the simulated world and lidar: ``python benchmarks/bench_sim.py``.

Prints, all measured in this run on this machine (one core, best of a few repeats):
1. physics steps/s: ``World.step`` (Python actuation + per-step collision check) against
   raw ``mujoco.mj_step(nstep=...)`` on the same model, with a constant command and with
   a command that changes every 10 ms (ramps active);
2. lidar microseconds per 812-beam scan: one ``mj_multiRay`` call against a Python loop
   of ``mj_ray`` (asserts identical distances);
3. the real-time factor of a 20 s drive on the straightaway with the lidar at 15 Hz,
   odometry at 100 Hz and a proportional lane keeper at 50 Hz;
4. on an imported map with curved walls (a ring hallway of radius 40 m rasterised at 5 cm,
   ~3,900 boxes, like Spielberg's ~4,150): microseconds per scan of the exact
   ``mj_multiRay`` cast against the hybrid (wall distance field + obstacles), with one
   obstacle spawned (asserts the two agree), the field's one-off build time, and where a
   physics step's time goes (``mj_kinematics`` poses every geom, static or not);
5. ``step_costs``: microseconds per ``World.step`` physics step on the straightaway, the
   imported ring and the generated race-like map (``race_map.py``, ~4,000 boxes) with the walls
   culled, and the ring with every wall in the physics, interleaved (thread CPU time);
6. ``lidar_vs_f1tenth_gym``: our lidar (``auto`` mode) against f1tenth_gym's
   ScanSimulator2D, 812 beams over 270 deg at the same poses along the generated maps'
   centerlines, in this process. f1tenth_gym is used only if importable: the ``f110_gym``
   package, or ``$F1TENTH_GYM_LASER_MODELS`` naming a checkout's ``gym/f110_gym/envs``.
   Real maps (f1tenth_racetracks, imported with ``sbamp-twin import-map``) can be given:
   ``python benchmarks/bench_sim.py --map MAP.yaml WORLD.xml CENTERLINE.csv`` (repeatable).
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from race_map import centerline as race_centerline
from race_map import race_map

from sbamp_twin.messages import DriveCommand, Pose2D
from sbamp_twin.sensors.lidar import GEOMGROUP, Lidar, LidarConfig, wall_field
from sbamp_twin.sensors.odometry import OdometrySensor
from sbamp_twin.sim.map_import import import_map
from sbamp_twin.sim.world import World, WorldConfig

ROOT = Path(__file__).resolve().parents[1]
TRACKS = ROOT / "models" / "tracks"
FIXTURES = ROOT / "tests" / "fixtures"


def track(name: str) -> Path:
    built = TRACKS / f"{name}.xml"
    return built if built.is_file() else FIXTURES / {"corridor_5x2": "corridor_5x2.xml",
                                                      "straightaway": "straight_40m.xml"}[name]


def best_of(fn, repeats: int = 5) -> float:
    return min(fn() for _ in range(repeats))


def bench_physics(xml: Path, n: int = 4000, rounds: int = 5) -> dict[str, float]:
    """Seconds per step, best over interleaved rounds (the machine is shared and noisy)."""
    world = World(xml, start=Pose2D(0.5, 0.0, 0.0))
    m, d = world.model, world.data

    def raw() -> None:
        mujoco.mj_step(m, d, nstep=n)

    def steady() -> None:
        world.step(n)

    def ramping() -> None:
        for k in range(n // 10):
            world.apply(DriveCommand(0.0, 1.0 + 0.2 * math.sin(0.1 * k), 0.3 * math.sin(0.05 * k)))
            world.step(10)

    cases = {"raw mj_step": raw, "World.step steady": steady, "World.step ramping": ramping}
    best = dict.fromkeys(cases, math.inf)
    for _ in range(rounds):
        for name, fn in cases.items():
            world.reset(Pose2D(0.5, 0.0, 0.0))
            world.apply(DriveCommand(0.0, 1.0, 0.0))
            world.step(300)  # up to speed: every case times a moving car
            t = time.perf_counter()
            fn()
            best[name] = min(best[name], (time.perf_counter() - t) / n)
    return best


def bench_clearance(xml: Path, start: Pose2D, k: int = 2000) -> tuple[float, float, int]:
    """Microseconds per ``World.clearance()`` call, the value, and the number of walls."""
    world = World(xml, start=start)
    world.step(100)

    def run() -> float:
        t = time.perf_counter()
        for _ in range(k):
            world.clearance()
        return (time.perf_counter() - t) / k

    return best_of(run), world.clearance(), len(world.static_walls())


def bench_lidar(xml: Path, repeats: int = 200) -> tuple[float, float, float]:
    world = World(xml, start=Pose2D(1.0, 0.1, 0.2))
    world.spawn_obstacle("post", "cylinder", Pose2D(3.0, 0.3, 0.0), (0.2, 0.2))
    world.step(200)
    lidar = Lidar(world, LidarConfig(noise_std=0.0))
    m, d = world.model, world.data
    geomid = np.zeros(1, dtype=np.int32)

    def loop_cast() -> np.ndarray:
        origin, dirs = lidar.world_rays()
        out = np.empty(len(dirs))
        for i, v in enumerate(dirs):
            out[i] = mujoco.mj_ray(m, d, origin, v, GEOMGROUP, True, -1, geomid)
        out[out > lidar.config.range_max] = -1.0  # mj_multiRay's cutoff
        return out

    fast, slow = lidar.cast(), loop_cast()
    if not np.array_equal(fast, slow):
        raise AssertionError(f"mj_multiRay and mj_ray disagree: max diff "
                             f"{np.max(np.abs(fast - slow)):.3e} m")

    def time_it(fn, k: int) -> float:
        t = time.perf_counter()
        for _ in range(k):
            fn()
        return (time.perf_counter() - t) / k

    multi = best_of(lambda: time_it(lidar.cast, repeats))
    loop = best_of(lambda: time_it(loop_cast, max(10, repeats // 10)))
    scan = best_of(lambda: time_it(lambda: lidar.scan(0.0), repeats))
    return multi, loop, scan


def bench_drive(xml: Path, seconds: float = 20.0) -> tuple[float, float, int, int]:
    world = World(xml, start=Pose2D(0.0, 0.3, 0.05))
    lidar = Lidar(world, LidarConfig(), np.random.default_rng(0))
    odom = OdometrySensor(world)
    dt = world.config.physics_dt
    scan_every, odom_every, ctrl_every = round(1 / 15 / dt), round(0.01 / dt), round(0.02 / dt)
    n_steps = round(seconds / dt)
    scans = 0
    wall = time.perf_counter()
    tick = 0
    while tick < n_steps:
        if tick % scan_every == 0:
            lidar.scan(tick * dt)
            scans += 1
        if tick % odom_every == 0:
            o = odom.measure(tick * dt)
        if tick % ctrl_every == 0:  # keep to y = 0 at 1.5 m/s
            steer = -1.0 * o.pose.y - 1.5 * o.pose.theta
            world.apply(DriveCommand(tick * dt, 1.5, steer))
        nxt = min((tick // k + 1) * k for k in (scan_every, odom_every, ctrl_every))
        world.step(min(nxt, n_steps) - tick)
        tick = min(nxt, n_steps)
    wall = time.perf_counter() - wall
    return seconds / wall, world.pose().x, scans, world.collision_count


def ring_map(directory: Path, r_mid: float = 40.0, half_width: float = 1.0,
             wall: float = 0.15, res: float = 0.05) -> Path:
    """A ring hallway as a map_server pgm + yaml, imported into a track world."""
    size = 2.0 * (r_mid + half_width + wall + 1.0)
    n = round(size / res)
    c = (np.arange(n) + 0.5) * res - 0.5 * size
    x, y = np.meshgrid(c, c[::-1])
    r = np.hypot(x, y)
    occ = (((r > r_mid - half_width - wall) & (r < r_mid - half_width))
           | ((r > r_mid + half_width) & (r < r_mid + half_width + wall)))
    img = np.where(occ, 0, 254).astype(np.uint8)
    (directory / "ring.pgm").write_bytes(b"P5\n%d %d\n255\n" % (n, n) + img.tobytes())
    (directory / "ring.yaml").write_text(
        f"image: ring.pgm\nresolution: {res}\norigin: [{-0.5 * size}, {-0.5 * size}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return import_map(directory / "ring.yaml", directory / "ring.xml").out_xml


def centerline_poses(centre: np.ndarray, count: int = 20) -> list[Pose2D]:
    """``count`` poses evenly spaced along a closed centerline, facing along it."""
    out = []
    for i in np.linspace(0, len(centre), count, endpoint=False).astype(int):
        a, b = centre[i], centre[(i + 1) % len(centre)]
        out.append(Pose2D(float(a[0]), float(a[1]), math.atan2(b[1] - a[1], b[0] - a[0])))
    return out


def f1tenth_gym_scanner(num_beams: int, fov: float, range_max: float):
    """f1tenth_gym's ``ScanSimulator2D`` if it can be imported, else None.

    Tried: the installed ``f110_gym`` package, then the ``laser_models.py`` of a checkout
    in ``$F1TENTH_GYM_LASER_MODELS`` (the directory ``gym/f110_gym/envs``: its package
    pins gym 0.19 and numpy <= 1.22, which do not install beside this project)."""
    try:
        from f110_gym.envs.laser_models import ScanSimulator2D
    except Exception:
        where = os.environ.get("F1TENTH_GYM_LASER_MODELS")
        if not where or not (Path(where) / "laser_models.py").is_file():
            return None
        sys.path.insert(0, where)
        try:
            from laser_models import ScanSimulator2D
        except Exception:
            return None
        finally:
            sys.path.remove(where)
    return ScanSimulator2D(num_beams, fov, max_range=range_max)


def lidar_vs_f1tenth_gym(world_xml: Path, map_yaml: Path, poses: list[Pose2D],
                         repeats: int = 30, rounds: int = 3) -> dict[str, object]:
    """Microseconds per 812-beam scan of our lidar (``auto`` mode, no obstacle) and of
    f1tenth_gym's ScanSimulator2D (None when it cannot be imported) on one map, at the
    same laser poses, interleaved per pose in this process (thread CPU time: the machine
    is shared). Also the mode ``auto`` picked, the wall count and the median |ours - gym|
    over beams both hit (the same map: ~ one cell)."""
    world = World(world_xml, start=poses[0])
    lidar = Lidar(world, LidarConfig(noise_std=0.0))
    cfg = lidar.config
    gym = f1tenth_gym_scanner(cfg.num_beams, cfg.fov, cfg.range_max)
    if gym is not None:
        gym.set_map(str(map_yaml), Path(map_yaml).with_name(
            _yaml_image(map_yaml)).suffix)

    def time_it(fn) -> float:
        t = time.thread_time()
        for _ in range(repeats):
            fn()
        return (time.thread_time() - t) / repeats

    ours = theirs = 0.0
    diffs = []
    for pose in poses:
        world.reset(pose)
        lp = world.laser_pose()
        laser = np.array([lp.x, lp.y, lp.theta])
        mine = lidar.cast()
        best_ours = best_gym = math.inf
        for _ in range(rounds):
            best_ours = min(best_ours, time_it(lidar.cast))
            if gym is not None:
                best_gym = min(best_gym, time_it(lambda laser=laser: gym.scan(laser, None)))
        ours += best_ours / len(poses)
        if gym is not None:
            theirs += best_gym / len(poses)
            other = gym.scan(laser, None)
            both = (mine >= 0.0) & (other < cfg.range_max)
            diffs.append(np.abs(mine[both] - other[both]))
    return {
        "walls": len(world.wall_geom_ids), "mode": lidar.mode, "ours_us": ours * 1e6,
        "gym_us": theirs * 1e6 if gym is not None else None,
        "median_diff_m": float(np.median(np.concatenate(diffs))) if diffs else None,
    }


def _yaml_image(map_yaml: Path) -> str:
    for line in Path(map_yaml).read_text().splitlines():
        if line.strip().startswith("image:"):
            return line.split(":", 1)[1].strip()
    raise ValueError(f"{map_yaml}: no image")


def step_costs(rounds: int = 7, steps: int = 2000, r_mid: float = 40.0) -> dict[str, float]:
    """Microseconds (thread CPU time, best of ``rounds``, interleaved) per ``World.step``
    physics step: the straightaway, the imported ring (``ring_map``) and the generated
    race map (``race_map``) with the walls culled (the default on big maps) and the ring
    with every wall in the physics; plus the wall count of each big map."""
    straight = TRACKS / "straightaway.xml"
    with tempfile.TemporaryDirectory() as tmp:
        ring_xml = ring_map(Path(tmp), r_mid=r_mid)
        race_xml = race_map(Path(tmp) / "race")
        ring = Pose2D(r_mid, 0.0, 0.5 * math.pi)
        race = centerline_poses(race_centerline(), 1)[0]
        cases = {
            "straightaway": (World(straight), Pose2D(0.0, 0.0, 0.0), 0.0),
            "ring, walls culled": (World(ring_xml), ring, r_mid),
            "race map, walls culled": (World(race_xml), race, None),
            "ring, every wall in the physics": (
                World(ring_xml, WorldConfig(cull_walls_above=10**9)), ring, r_mid),
        }
    best = dict.fromkeys(cases, math.inf)
    for _ in range(rounds):
        for name, (world, start, radius) in cases.items():
            world.reset(start)
            steer = math.atan(world.config.car.wheelbase / radius) if radius else 0.0
            world.apply(DriveCommand(0.0, 2.0, steer))  # 2 m/s along the ring / straight on
            n = steps if radius is not None else steps // 4  # the race map bends: 0.5 s, 1 m
            t0 = time.thread_time()
            for _ in range(n // 10):
                world.step(10)
            best[name] = min(best[name], (time.thread_time() - t0) / n * 1e6)
            assert world.collision_count == 0, f"{name}: the benchmark car hit a wall"
    out = dict(best)
    out["ring walls"] = float(len(cases["ring, walls culled"][0].wall_geom_ids))
    out["race map walls"] = float(len(cases["race map, walls culled"][0].wall_geom_ids))
    return out


def bench_imported_map(r_mid: float = 40.0, repeats: int = 20) -> dict[str, float]:
    """Exact vs hybrid lidar and the physics step on an imported curved map."""
    with tempfile.TemporaryDirectory() as tmp:
        xml = ring_map(Path(tmp), r_mid=r_mid)
        world = World(xml, start=Pose2D(r_mid, 0.0, 0.5 * math.pi))
    world.apply(DriveCommand(0.0, 1.0, 0.0))
    world.step(300)
    world.spawn_obstacle("crate", "box", Pose2D(r_mid, 2.0, 0.3), (0.2, 0.2))
    t = time.perf_counter()
    wall_field(world)
    build = time.perf_counter() - t
    exact = Lidar(world, LidarConfig(noise_std=0.0, mode="exact"))
    hybrid = Lidar(world, LidarConfig(noise_std=0.0))  # auto: hybrid above 64 wall geoms
    assert hybrid.mode == "hybrid"
    a, b = exact.cast(), hybrid.cast()
    if not (np.array_equal(a >= 0, b >= 0) and np.max(np.abs(a - b)) < 1e-4):
        raise AssertionError(f"hybrid and exact casts disagree by {np.max(np.abs(a - b)):.3e} m")

    def time_it(fn, k: int) -> float:
        t = time.perf_counter()
        for _ in range(k):
            fn()
        return (time.perf_counter() - t) / k

    m, d = world.model, world.data
    out = {
        "walls": float(len(world.wall_geom_ids)),
        "max_diff_m": float(np.max(np.abs(a - b))),
        "build_s": build,
        "exact_s": best_of(lambda: time_it(exact.cast, repeats), 3),
        "hybrid_s": best_of(lambda: time_it(hybrid.cast, 10 * repeats), 3),
    }
    for name, fn in (("mj_step", mujoco.mj_step), ("mj_kinematics", mujoco.mj_kinematics),
                     ("mj_collision", mujoco.mj_collision)):
        out[name] = best_of(lambda fn=fn: time_it(lambda: fn(m, d), 2000), 3)
    return out


def print_step_costs() -> None:
    res = step_costs()
    base = res["straightaway"]
    print(f"\n| World.step, 2 m/s ({res['ring walls']:.0f}-box ring, "
          f"{res['race map walls']:.0f}-box race map) | us/step | x straightaway |")
    print("|-------------------------------------------------------|---------|----------------|")
    for name, us in res.items():
        if "walls" not in name or "every" in name or "culled" in name:
            print(f"| {name:<53} | {us:7.2f} | {us / base:14.2f} |")


def print_lidar_vs_gym(maps: list[tuple[str, Path, Path, list[Pose2D]]]) -> None:
    print("\n| lidar, 812 beams, 270 deg      | boxes | auto mode | ours us | f1tenth_gym us |"
          " ours / gym | median |ours-gym| m |")
    print("|--------------------------------|-------|-----------|---------|----------------|"
          "------------|---------------------|")
    for name, yaml_path, xml, poses in maps:
        r = lidar_vs_f1tenth_gym(xml, yaml_path, poses)
        gym = r["gym_us"]
        cols = (f"{gym:14.0f} | {r['ours_us'] / gym:10.2f} | {r['median_diff_m']:19.3f}"
                if gym is not None else f"{'not installed':>14} | {'-':>10} | {'-':>19}")
        print(f"| {name:<30} | {r['walls']:5d} | {r['mode']:<9} | {r['ours_us']:7.0f} | {cols} |")


def generated_maps(tmp: Path) -> list[tuple[str, Path, Path, list[Pose2D]]]:
    ring_dir, race_dir = tmp / "ring", tmp / "race"
    ring_dir.mkdir()
    ring_xml = ring_map(ring_dir)
    a = np.linspace(0.0, 2.0 * math.pi, 720, endpoint=False)
    ring_centre = np.column_stack((40.0 * np.cos(a), 40.0 * np.sin(a)))
    race_xml = race_map(race_dir)
    return [("generated ring (r = 40 m)", ring_dir / "ring.yaml", ring_xml,
             centerline_poses(ring_centre)),
            ("generated race map", race_dir / "race.yaml", race_xml,
             centerline_poses(race_centerline()))]


def main() -> int:
    extra = []
    args = sys.argv[1:]
    while args[:1] == ["--map"] and len(args) >= 4:  # --map MAP.yaml WORLD.xml CENTER.csv
        yaml_path, xml, csv = (Path(a) for a in args[1:4])
        centre = np.loadtxt(csv, delimiter=",", comments="#")[:, :2]
        extra.append((yaml_path.stem, yaml_path, xml, centerline_poses(centre)))
        args = args[4:]
    if args:
        print("usage: bench_sim.py [--map MAP.yaml WORLD.xml CENTERLINE.csv]...")
        return 2
    corridor, straight = track("corridor_5x2"), track("straightaway")
    indoor = TRACKS / "indoor_loop.xml"
    print(f"mujoco {mujoco.__version__}, python {sys.version.split()[0]}")
    print(f"tracks: {corridor.relative_to(ROOT)}, {straight.relative_to(ROOT)}\n")

    print("| physics (1 ms step)        | track        | us/step | steps/s | x raw |")
    print("|----------------------------|--------------|---------|---------|-------|")
    for xml in (corridor, straight, indoor):
        if not xml.is_file():
            continue
        res = bench_physics(xml)
        base = res["raw mj_step"]
        for name, sec in res.items():
            print(f"| {name:<26} | {xml.stem:<12} | {sec * 1e6:7.1f} | {1 / sec:7.0f} |"
                  f" {sec / base:5.2f} |")

    multi, loop, scan = bench_lidar(corridor)
    print("\n| lidar (812 beams, corridor)        | us/scan |")
    print("|------------------------------------|---------|")
    print(f"| one mj_multiRay (Lidar.cast)       | {multi * 1e6:7.0f} |")
    print(f"| Lidar.scan (cast + REP 117 + noise)| {scan * 1e6:7.0f} |")
    print(f"| Python loop of mj_ray              | {loop * 1e6:7.0f} |")
    print(f"multiRay is {loop / multi:.1f}x faster than the loop; distances identical")

    print("\n| clearance()  | walls | us/call | clearance m |")
    print("|--------------|-------|---------|-------------|")
    for xml, start in ((corridor, Pose2D(2.0, 0.0, 0.0)), (indoor, None)):
        if not xml.is_file():
            continue
        if start is None:  # first centerline point of the loop, facing the second
            pts = np.loadtxt(xml.with_suffix(".csv"), delimiter=",", comments="#")[:2, :2]
            start = Pose2D(pts[0, 0], pts[0, 1], math.atan2(*(pts[1] - pts[0])[::-1]))
        sec, value, walls = bench_clearance(xml, start)
        print(f"| {xml.stem:<12} | {walls:5d} | {sec * 1e6:7.1f} | {value:11.3f} |")

    res = bench_imported_map()
    ex_us, hy_us = res["exact_s"] * 1e6, res["hybrid_s"] * 1e6
    title = f"imported ring map, {res['walls']:.0f} boxes, 812 beams, 1 obstacle"
    print(f"\n| {title:<55} | us/scan |")
    print("|---------------------------------------------------------|---------|")
    print(f"| exact: one mj_multiRay over every geom                  | {ex_us:7.0f} |")
    print(f"| hybrid: wall distance field + mj_multiRay on obstacles  | {hy_us:7.0f} |")
    print(f"hybrid is {res['exact_s'] / res['hybrid_s']:.1f}x faster than exact; max difference "
          f"{res['max_diff_m']:.1e} m; field built once in {res['build_s']:.2f} s")
    print(f"physics on this map (us): mj_step {res['mj_step'] * 1e6:.1f}, of which "
          f"mj_kinematics {res['mj_kinematics'] * 1e6:.1f} (poses every geom) and "
          f"mj_collision {res['mj_collision'] * 1e6:.1f}")

    print_step_costs()
    with tempfile.TemporaryDirectory() as tmp:
        print_lidar_vs_gym(generated_maps(Path(tmp)) + extra)

    rtf, x, scans, collisions = bench_drive(straight)
    print(f"\n20 s drive on {straight.stem} at 1.5 m/s, lidar 15 Hz + odometry 100 Hz + "
          f"control 50 Hz:")
    print(f"real-time factor {rtf:.1f}x ({scans} scans, ended at x = {x:.1f} m, "
          f"{collisions} collisions)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
