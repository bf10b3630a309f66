"""Planning benchmarks: grid update time per 812-beam scan, the closed loop's planning cycle and
mapping path against their former Python (replayed from real runs), and our RRT* against OMPL's
RRTstar.

The closed-loop part records every mapping and planning call of a real SBAMP run (scans fused
and footprints cleared per scan; per planning cycle the collision snapshot, the next waypoint
and the RRT* plan), replays the calls through the package and through the former numpy
versions (``planning_baseline.py``), checks that both give identical results and prints each
one's cost and the ratio.

Both planners of the OMPL comparison get the same inflated grid (the CollisionMap's ``blocked``
cells), start, goal, goal tolerance and steering range; OMPL checks motions by sampling states
at half a cell (through a Python validity callback, which costs it time), ours walks the grid
exactly. Printed ratios are ours / OMPL: cost ratio < 1 means our path is shorter at that
budget.

    python benchmarks/bench_planning.py [--quick] [--loop-only]
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from sbamp_twin.messages import OccupancyGrid, Pose2D, Scan
from sbamp_twin.planning.collision_map import CollisionMap
from sbamp_twin.planning.next_waypoint import NextWaypointSelector
from sbamp_twin.planning.occupancy_grid import OccupancyGridMapper
from sbamp_twin.planning.rrt_star import RRTStar, RRTStarConfig

sys.path.insert(0, str(Path(__file__).parent))  # the baseline module next to this file


def corridor_scan(pose: Pose2D, n: int = 812) -> Scan:
    """Exact scan of walls y = +-1 m (long grazing beams: a worst case for traversal)."""
    amin, inc = -np.deg2rad(135.0), np.deg2rad(270.0) / (n - 1)
    a = pose.theta + amin + inc * np.arange(n)
    with np.errstate(divide="ignore"):
        t = np.where(np.sin(a) > 0, (1.0 - pose.y) / np.sin(a),
                     np.where(np.sin(a) < 0, (-1.0 - pose.y) / np.sin(a), np.inf))
    t[t > 25.0] = np.inf
    return Scan(0.0, amin, inc, 0.05, 25.0, t.astype(np.float32))


def _time_scans(mapper: OccupancyGridMapper, scans, poses, passes: int = 3) -> float:
    """Best of ``passes`` mean us/scan over the sequence (each pass on a fresh copy of the grid;
    the machine is shared, so the best pass is the least disturbed one)."""
    best = float("inf")
    for _ in range(passes):
        m = copy.deepcopy(mapper)
        t0 = time.perf_counter()
        for s, p in zip(scans, poses, strict=True):
            m.update(s, p)
        best = min(best, (time.perf_counter() - t0) / len(scans) * 1e6)
    return best


def bench_grid(n_scans: int) -> None:
    from grid_baseline import LegacyMapper

    rng = np.random.default_rng(0)
    poses = [Pose2D(0.02 * i, 0.1 * np.sin(i / 7), 0.05 * np.sin(i / 5)) for i in range(n_scans)]
    exact = [corridor_scan(p) for p in poses]
    noisy = [Scan(s.stamp, s.angle_min, s.angle_increment, s.range_min, s.range_max,
                  (s.ranges + rng.normal(0.0, 0.02, s.num_beams)).astype(np.float32))
             for s in exact]
    print("grid update, 812-beam scans of a 2 m corridor (returns up to 25 m), "
          "50 m x 10 m grid at 0.05 m (best of 3 passes):")
    for label, scans in (("exact ranges", exact), ("ranges + 2 cm noise", noisy)):
        times = {}
        for name, cls in (("before (6e11e5b)", LegacyMapper), ("now", OccupancyGridMapper)):
            m = cls(bounds=(-5.0, -5.0, 45.0, 5.0))
            m.update(scans[0], poses[0])  # compile / load the cache
            m = cls(bounds=(-5.0, -5.0, 45.0, 5.0))
            times[name] = _time_scans(m, scans, poses)
        us = times["now"]
        print(f"  {label:20s} before {times['before (6e11e5b)']:7.1f} us/scan, now {us:7.1f} "
              f"us/scan ({times['before (6e11e5b)'] / us:.1f}x; goal <= 1000 us: "
              f"{'OK' if us <= 1000 else 'MISSED'})")
    m = OccupancyGridMapper(bounds=(-5.0, -5.0, 45.0, 5.0))
    for s, p in zip(noisy, poses, strict=True):
        m.update(s, p)
    t0 = time.perf_counter()
    for _ in range(20):
        m._snapshot = None
        m.collision_map()
    snap_us = (time.perf_counter() - t0) / 20 * 1e6
    print(f"  collision_map() snapshot rebuild {snap_us:.0f} us (cached while no cell flips)")


def record_calls(scenario) -> tuple[list[tuple], object]:
    """Run ``scenario`` and record, in order, every call the stack makes to its mapper, its
    waypoint selector and its planner (with the arguments); returns them and the SimRun."""
    from sbamp_twin.runtime.sim_runner import SimRun

    run = SimRun(scenario)
    stack, calls = run.stack, []

    def recorded(kind: str, fn):
        def call(*args):
            calls.append((kind, args))
            return fn(*args)
        return call

    mapper, selector = stack.mapper, stack.selector
    mapper.update = recorded("update", mapper.update)
    mapper.clear_footprint = recorded("footprint", mapper.clear_footprint)
    mapper.collision_map = recorded("snapshot", mapper.collision_map)
    selector.select = recorded("select", selector.select)
    stack.run_planner = recorded("plan", stack.run_planner)
    run.run()
    return calls, run


def _same_plan(a, b) -> bool:
    return (a.status == b.status and a.iterations == b.iterations and a.tree_size == b.tree_size
            and (a.cost == b.cost or (math.isnan(a.cost) and math.isnan(b.cost)))
            and ((a.path is None and b.path is None)
                 or (a.path is not None and b.path is not None
                     and np.array_equal(a.path.points, b.path.points)))
            and np.array_equal(a.tree_edges, b.tree_edges))


def replay_calls(calls, run, legacy: bool) -> tuple[dict[str, float], list]:
    """Replay recorded calls through fresh objects (the package's, or the baseline's when
    ``legacy``); returns the seconds spent per kind of call and every call's result."""
    from planning_baseline import LegacyMapper, LegacyRRTStar, LegacySelector

    cfg, track = run.stack.config, run.track
    mapper = (LegacyMapper if legacy else OccupancyGridMapper)(cfg.grid, bounds=track.bounds)
    selector = (LegacySelector if legacy else NextWaypointSelector)(track.centerline,
                                                                    cfg.waypoint)
    planner = (LegacyRRTStar if legacy else RRTStar)(cfg.planner,
                                                     rng=np.random.default_rng(1))
    spent = dict.fromkeys(("update", "footprint", "snapshot", "select", "plan"), 0.0)
    out: list = []
    free = waypoint = None  # this replay's latest snapshot and goal, as the stack passes them
    for kind, args in calls:
        t0 = time.perf_counter()
        if kind == "update":
            r = mapper.update(*args)
        elif kind == "footprint":
            r = mapper.clear_footprint(*args)
        elif kind == "snapshot":
            r = free = mapper.collision_map()
        elif kind == "select":
            r = waypoint = selector.select(args[0], free, *args[2:])
        else:
            req = args[0]
            r = planner.plan(req.start, waypoint.xy, free, req.stamp)
        spent[kind] += time.perf_counter() - t0
        out.append(r)
    return spent, out


def _results_equal(a: list, b: list) -> bool:
    for x, y in zip(a, b, strict=True):
        if isinstance(x, CollisionMap):
            same = (np.array_equal(x.blocked, y.blocked) and np.array_equal(x.occupied, y.occupied)
                    and np.array_equal(x.free_cells(), y.free_cells()))
        elif hasattr(x, "status"):
            same = _same_plan(x, y)
        else:
            same = x == y
        if not same:
            return False
    return True


def bench_closed_loop(duration: float, passes: int) -> None:
    """The planning cycle's and the mapping path's cost in real runs, against the former
    numpy versions, replayed from the same recorded calls (best of ``passes``)."""
    from bench_stack import track_scenario

    from sbamp_twin.scenario import load_scenario

    root = Path(__file__).resolve().parents[1]
    runs = {"straightaway": load_scenario(root / "scenarios" / "straightaway.yaml")
            .with_overrides(duration_s=duration, record={"rerun": False, "mcap": False}),
            "indoor_loop": track_scenario("indoor_loop", duration)}
    print(f"\nclosed loop, SBAMP, {duration:g} s per track: the mapping and planning calls of the "
          f"run replayed through the former numpy code (before) and the package (now), best of "
          f"{passes}; results identical:")
    print(f"  {'track':13s} {'calls':>24s} {'before':>10s} {'now':>10s} {'ratio':>7s}")
    for name, scenario in runs.items():
        calls, run = record_calls(scenario)
        n_scans = sum(k == "update" for k, _ in calls)
        n_plans = sum(k == "plan" for k, _ in calls)
        best = {True: {}, False: {}}
        results = {}
        replay_calls(calls, run, True)  # warm: load the kernels
        replay_calls(calls, run, False)
        for _ in range(passes):
            for legacy in (True, False):
                spent, results[legacy] = replay_calls(calls, run, legacy)
                for k, v in spent.items():
                    best[legacy][k] = min(best[legacy].get(k, math.inf), v)
        if not _results_equal(results[True], results[False]):
            raise SystemExit(f"{name}: the replays differ: the change is not bit-identical")
        rows = (("per scan: fuse", ("update",), n_scans, 1e6, "us"),
                ("per scan: footprint", ("footprint",), n_scans, 1e6, "us"),
                ("per cycle: snapshot", ("snapshot",), n_plans, 1e3, "ms"),
                ("per cycle: waypoint", ("select",), n_plans, 1e3, "ms"),
                ("per cycle: RRT* plan", ("plan",), n_plans, 1e3, "ms"),
                ("per cycle: all three", ("snapshot", "select", "plan"), n_plans, 1e3, "ms"),
                ("whole run", tuple(best[True]), 1, 1e3, "ms"))
        for label, kinds, count, scale, unit in rows:
            b = sum(best[True][k] for k in kinds) / count * scale
            now = sum(best[False][k] for k in kinds) / count * scale
            print(f"  {name:13s} {label:>24s} {b:7.3f} {unit} {now:7.3f} {unit} "
                  f"{b / now:6.2f}x")
        print(f"  ({name}: {n_scans} scans, {n_plans} planning cycles in {duration:g} s of "
              f"sim; the snapshot now also lists the free cells RRT* samples, which the "
              f"former plan did)")


def hallway_loop_map() -> OccupancyGrid:
    """A map_server-like map: a 30 m x 14 m hallway loop, 2 m wide, with a few pillars."""
    res = 0.05
    d = np.full((round(14 / res), round(30 / res)), 100, dtype=np.int8)
    d[round(1 / res) : round(13 / res), round(1 / res) : round(29 / res)] = 0
    d[round(3 / res) : round(11 / res), round(3 / res) : round(27 / res)] = 100
    for x, y in ((8.0, 2.0), (20.0, 12.0), (28.0, 7.0)):
        d[round((y - 0.2) / res) : round((y + 0.2) / res),
          round((x - 0.2) / res) : round((x + 0.2) / res)] = 100
    return OccupancyGrid(0.0, res, Pose2D(0.0, 0.0, 0.0), d)


def problems(quick: bool):
    out = []
    try:
        from sbamp_twin.sim.tracks import load_track, rasterize

        for name in ("indoor_loop",) if quick else ("indoor_loop", "straightaway"):
            tr = load_track(name)
            cl = tr.centerline
            s_goal = 0.5 * cl.length if cl.closed else cl.length - 0.5
            out.append((name, rasterize(tr), cl.point_at(0.3), cl.point_at(s_goal)))
    except ImportError as exc:
        print(f"(tracks unavailable: {exc})")
    out.append(("hallway_loop (map_server-like)", hallway_loop_map(), np.array([2.0, 2.0]),
                np.array([28.0, 12.0])))
    return out


def ours(cm: CollisionMap, start, goal, budget: float, seed: int) -> tuple[float, float, int]:
    cfg = RRTStarConfig(max_iterations=None, time_budget_s=budget, max_nodes=20000,
                        report_tree_edges=False)
    p = RRTStar(cfg, rng=np.random.default_rng(seed))
    # Time to first solution: small iteration chunks until solved.
    first = RRTStar(RRTStarConfig(max_iterations=32, max_nodes=20000, report_tree_edges=False),
                    rng=np.random.default_rng(seed))
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < budget:
        if first.plan(Pose2D(*start, 0.0), goal, cm, 0.0).solved:
            break
    t_first = time.perf_counter() - t0
    res = p.plan(Pose2D(*start, 0.0), goal, cm, 0.0)
    return res.cost, t_first, res.iterations


def _ompl_setup(cm: CollisionMap, start, goal, seed: int, first_only: bool):
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.RNG.setSeed(seed + 1)  # OMPL rejects seed 0
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    xmin, ymin, xmax, ymax = cm.bounds
    space = ob.RealVectorStateSpace(2)
    b = ob.RealVectorBounds(2)
    b.setLow(0, xmin)
    b.setLow(1, ymin)
    b.setHigh(0, xmax - 1e-6)
    b.setHigh(1, ymax - 1e-6)
    space.setBounds(b)
    ss = og.SimpleSetup(space)
    blocked, res, ox, oy = cm.blocked, cm.resolution, cm.origin.x, cm.origin.y

    def valid(state) -> bool:
        c, r = int((state[0] - ox) / res), int((state[1] - oy) / res)
        return 0 <= r < blocked.shape[0] and 0 <= c < blocked.shape[1] and not blocked[r, c]

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(0.5 * res / space.getMaximumExtent())
    s, g = space.allocState(), space.allocState()
    s[0], s[1] = float(start[0]), float(start[1])
    g[0], g[1] = float(goal[0]), float(goal[1])
    ss.setStartAndGoalStates(s, g, RRTStarConfig().goal_tolerance)
    planner = og.RRTstar(si)
    planner.setRange(RRTStarConfig().step_size)
    ss.setPlanner(planner)
    obj = ob.PathLengthOptimizationObjective(si)
    if first_only:
        # Any path satisfies an infinite threshold: RRTstar returns at its first solution.
        obj.setCostThreshold(ob.Cost(float("inf")))
    ss.setOptimizationObjective(obj)
    return ss


def ompl_cost(cm: CollisionMap, start, goal, budget: float, seed: int) -> float:
    ss = _ompl_setup(cm, start, goal, seed, first_only=False)
    ss.solve(budget)
    if not ss.haveExactSolutionPath():
        return float("inf")
    return float(ss.getSolutionPath().length())


def ompl_first(cm: CollisionMap, start, goal, budget: float, seed: int) -> float:
    """Seconds OMPL's RRTstar takes to its first exact solution (inf if none in budget)."""
    ss = _ompl_setup(cm, start, goal, seed, first_only=True)
    t0 = time.perf_counter()
    ss.solve(budget)
    dt = time.perf_counter() - t0
    return dt if ss.haveExactSolutionPath() else float("inf")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one track, two budgets, one seed")
    ap.add_argument("--loop-only", action="store_true",
                    help="only the closed-loop replay (planning cycle and mapping path)")
    args = ap.parse_args()
    bench_closed_loop(10.0 if args.quick else 20.0, 3)
    if args.loop_only:
        return
    bench_grid(50 if args.quick else 300)
    budgets = (0.05, 0.2) if args.quick else (0.05, 0.2, 1.0)
    seeds = (0,) if args.quick else (0, 1, 2)
    try:
        import ompl  # noqa: F401
        have_ompl = True
    except ImportError:
        have_ompl = False
        print("OMPL not installed (pip install ompl): printing our numbers only")
    for name, grid, start, goal in problems(args.quick):
        cm = CollisionMap.from_grid(grid)
        ours(cm, start, goal, 0.01, 0)  # warm the compiled kernels
        print(f"\n{name}: {grid.width}x{grid.height} cells, start {start.round(2)}, goal "
              f"{goal.round(2)}, straight line {np.linalg.norm(goal - start):.2f} m")
        print(f"{'budget':>7} {'ours cost':>10} {'OMPL cost':>10} {'ratio':>7} "
              f"{'ours t_first':>13} {'OMPL t_first':>13} {'ours iters':>11}")
        for budget in budgets:
            mine, theirs, tf, of, iters = [], [], [], [], []
            for seed in seeds:
                c, t_first, it = ours(cm, start, goal, budget, seed)
                mine.append(c)
                tf.append(t_first)
                iters.append(it)
                theirs.append(ompl_cost(cm, start, goal, budget, seed) if have_ompl
                              else float("nan"))
                of.append(ompl_first(cm, start, goal, budget, seed) if have_ompl
                          else float("nan"))
            m, o = float(np.median(mine)), float(np.median(theirs))
            print(f"{budget:7.2f} {m:10.3f} {o:10.3f} {m / o:7.3f} {np.median(tf) * 1e3:10.1f} ms "
                  f"{np.median(of) * 1e3:10.1f} ms {int(np.median(iters)):11d}")
        print("  (t_first: median time to a first path, capped at the budget; inf: none)")


if __name__ == "__main__":
    main()
