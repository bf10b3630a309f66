"""Benchmark: the controller side, as ratios against a baseline measured in the same run.

``fit``: SEDS segment fit and velocity query, ours against the authors' recipe.
``step``: the control step of the closed loop (controller + safety filter, and apart the
safety layer's checks of odometry and scans), against another git revision of this tree.

Run: ``python benchmarks/bench_controller.py fit [--segments 30] [--seed 0]`` and
``python benchmarks/bench_controller.py step [--against main] [--scenario ...yaml]
[--duration 20] [--repeat 5] [--rtf]`` (no sub-command: both, ``step`` without a baseline).

``fit``: the baseline is the authors' public recipe re-implemented here from its
description, as a yardstick only (it is not product code): per fit, a 2-component
scikit-learn GMM on (position, velocity) of 10 points of the straight line start -> goal,
A_hat_k by least squares on the points the GMM assigns to component k, then one cvxpy/SCS
solve per component of min |A - A_hat|_F s.t. A + A^T << -1e-6 I (their strict inequality
approximated by a tiny margin); a velocity query evaluates gamma_k with the 4-D GMM and a
zero-velocity placeholder (``predict_proba`` on [x, y, 0, 0]). Printed (per segment the best
of ``--repeat`` fits): median and p90 per fit and per single-point query for each variant,
and the ratios baseline / ours measured in the same run on the same random segments.

``step``: one closed-loop run per scenario and arm (recorders off) logs what reached the
controller and the safety layer (odometry, scans, plans, control ticks with the map they
read); that trace is then replayed, without the physics, through a fresh controller and
safety layer of this tree and of ``--against`` (a checkout of that revision in a temp
folder, each in its own process; ``--rounds`` processes per tree, the trees alternating),
``--repeat`` passes each after one warm-up pass (the kernels' cache loads), best pass kept.
Printed per run: us per control step and per step for the input checks, the ratio
baseline / ours, and how many steps gave bit-identical
commands and controller states (every float of both compared as bytes). With ``--rtf`` it
then times whole closed-loop runs (recorders off) of both trees, alternating, each in a
fresh process with its kernels loaded and after a 1 s warm-up, and prints the best
real-time factor of each and their ratio (``--rtf-scenario``: a scenario file or
``track:NAME`` for a plain drive).
"""

from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")


# -- SEDS fit and query (``fit``) -----------------------------------------------------------

class AuthorsRecipe:
    """The yardstick: what the authors' node computes on every odometry message."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, seed: int) -> None:
        import cvxpy as cp
        from sklearn.mixture import GaussianMixture

        pos = np.linspace(start, goal, 10)
        vel = np.repeat(((goal - start) / 1.0)[None], 10, axis=0)
        X = np.hstack((pos, vel))
        self.gmm = GaussianMixture(n_components=2, random_state=seed, reg_covar=1e-6).fit(X)
        labels = self.gmm.predict(X)
        self.goal = goal
        self.A = np.zeros((2, 2, 2))
        for k in range(2):
            m = labels == k
            e = pos[m] - goal if m.any() else pos - goal
            v = vel[m] if m.any() else vel
            A_hat = np.linalg.lstsq(e, v, rcond=None)[0].T
            A = cp.Variable((2, 2))
            prob = cp.Problem(
                cp.Minimize(cp.norm(A - A_hat, "fro")), [A + A.T << -1e-6 * np.eye(2)]
            )
            prob.solve(solver=cp.SCS)
            self.A[k] = A.value if A.value is not None else -np.eye(2)

    def velocity(self, x: np.ndarray) -> np.ndarray:
        g = self.gmm.predict_proba(np.array([[x[0], x[1], 0.0, 0.0]]))[0]
        return np.einsum("k,kij,j->i", g, self.A, x - self.goal)


def _time_fits(make, segments, repeat: int) -> tuple[np.ndarray, list]:
    """Per segment, the best of ``repeat`` fits (the machines are shared: the minimum is
    the least disturbed measurement)."""
    out, models = [], []
    for s, g in segments:
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            m = make(s, g)
            best = min(best, time.perf_counter() - t0)
        out.append(best)
        models.append(m)
    return np.array(out), models


def _time_queries(models, points, repeat: int) -> np.ndarray:
    out = []
    for m, x in zip(models, points, strict=True):
        m.velocity(x)  # warm
        t0 = time.perf_counter()
        for _ in range(repeat):
            m.velocity(x)
        out.append((time.perf_counter() - t0) / repeat)
    return np.array(out)


def _fmt(a: np.ndarray) -> str:
    return f"median {np.median(a) * 1e6:9.1f} us   p90 {np.percentile(a, 90) * 1e6:9.1f} us"


def fit_main(args: argparse.Namespace) -> None:
    rng = np.random.default_rng(args.seed)
    starts = rng.uniform(-5, 5, size=(args.segments, 2))
    lengths = rng.uniform(0.5, 2.0, size=args.segments)
    ang = rng.uniform(-np.pi, np.pi, size=args.segments)
    goals = starts + lengths[:, None] * np.column_stack((np.cos(ang), np.sin(ang)))
    segments = list(zip(starts, goals, strict=True))
    queries = starts + 0.3 * (goals - starts) + rng.normal(scale=0.3, size=starts.shape)

    from sbamp_twin.controllers.hurwitz import lambda_max_lyapunov
    from sbamp_twin.controllers.seds import fit

    warnings.filterwarnings("ignore")  # sklearn/SCS chatter on degenerate line data
    # Warm up imports and caches so the first fit of any variant is not penalised.
    fit(starts[0], goals[0])
    fit(starts[0], goals[0], gmm="sklearn")
    AuthorsRecipe(starts[0], goals[0], args.seed)

    variants = {
        "ours (em, K=2)": lambda s, g: fit(s, g, n_components=2),
        "ours (sklearn GMM, K=2)": lambda s, g: fit(s, g, n_components=2, gmm="sklearn"),
        "ours (shared Lyapunov P, K=2)": lambda s, g: fit(s, g, stability="shared_lyapunov"),
        "authors' recipe": lambda s, g: AuthorsRecipe(s, g, args.seed),
    }
    fit_t, q_t, lam = {}, {}, {}
    for name, make in variants.items():
        fit_t[name], models = _time_fits(make, segments, args.repeat)
        q_t[name] = _time_queries(models, queries, repeat=200 if "authors" not in name else 20)
        # the certificate of each model: lambda_max(A^T P + P A), P = I unless shared
        lam[name] = max(
            float(np.max(lambda_max_lyapunov(m.A, getattr(m, "P", np.eye(2))))) for m in models
        )

    print(f"SEDS segment fit and single-point velocity query, {args.segments} random segments")
    for name in variants:
        print(f"  {name:32s} fit   {_fmt(fit_t[name])}")
        print(f"  {'':32s} query {_fmt(q_t[name])}   max lambda_max(A'P+PA) {lam[name]:+.2e}")
    base = "authors' recipe"
    ours = "ours (em, K=2)"
    print(
        f"ratio authors/ours (median): fit {np.median(fit_t[base]) / np.median(fit_t[ours]):.1f}x,"
        f" query {np.median(q_t[base]) / np.median(q_t[ours]):.1f}x"
    )
    print(
        "goals: fit <= 1000 us -> "
        f"{'met' if np.median(fit_t[ours]) <= 1e-3 else 'NOT met'}, query <= 10 us -> "
        f"{'met' if np.median(q_t[ours]) <= 1e-5 else 'NOT met'} (medians, this machine)"
    )


# -- the control step in the closed loop (``step``) ------------------------------------------

ROOT = Path(__file__).resolve().parents[1]
_STEP_DEFAULTS = ("scenarios/straightaway.yaml", "scenarios/exp3_loop_disturbances.yaml")
_RTF_DEFAULTS = ("scenarios/straightaway.yaml", "track:indoor_loop")


def _scenario(path: str, arm: str, duration: float):
    """A scenario file, or ``track:NAME``: a plain drive of that track (no disturbances)."""
    if path.startswith("track:"):
        from sbamp_twin.scenario import _validate

        return _validate({"name": f"bench_{path[6:]}", "track": path[6:], "arm": arm,
                          "duration_s": duration, "stop_at_end": False,
                          "record": {"rerun": False, "mcap": False}}, "bench_controller")
    from sbamp_twin.scenario import load_scenario

    sc = load_scenario(ROOT / path if not Path(path).is_absolute() else Path(path))
    return sc.with_overrides(arm=arm, duration_s=duration, stop_at_end=False)


def closed_loop_rtf(path: str, arm: str, duration: float) -> float:
    """Real-time factor of one closed-loop run, recorders off, after every kernel is loaded
    (or compiled) and a 1 s warm-up run: imports and kernel loads are not the loop's."""
    from sbamp_twin.kernel_cache import compile_all
    from sbamp_twin.runtime.sim_runner import run_scenario

    compile_all()
    run_scenario(_scenario(path, arm, 1.0), None, record=False)
    t0 = time.perf_counter()
    res = run_scenario(_scenario(path, arm, duration), None, record=False)
    return float(res.metrics["duration_s"]) / (time.perf_counter() - t0)


def _rtf_in(tree: Path, path: str, arm: str, duration: float) -> float:
    """``closed_loop_rtf`` in a fresh process that imports the package from ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "_rtf", path, arm,
                          str(duration)], env=env, check=True, capture_output=True, text=True)
    return float(out.stdout.split()[-1])


def _map_data(free) -> tuple | None:
    """A collision map as plain arrays: each tree rebuilds it with its own class (and
    without the caches the recording run filled)."""
    if free is None:
        return None
    o = free.origin
    return (np.array(free.blocked), np.array(free.occupied), free.resolution, (o.x, o.y, o.theta))


def record_trace(path: str, arm: str, duration: float) -> dict:
    """Run the closed loop once and log, in order, what reached the controller and the safety
    layer (odometry, scans, plans with the map they were adopted under, control steps with
    the odometry and map they read): the stack's inputs, free of the physics."""
    from sbamp_twin.runtime.sim_runner import SimRun

    run = SimRun(_scenario(path, arm, duration))
    stack = run.stack
    events: list[tuple] = []
    maps: dict[int, int] = {}  # id(map) -> index into map_data
    map_data: list[tuple | None] = []

    def ref(free) -> int:
        if free is None:
            return -1
        if id(free) not in maps:
            maps[id(free)] = len(map_data)
            map_data.append(_map_data(free))
        return maps[id(free)]

    on_odometry, on_scan, on_plan, control = (stack.on_odometry, stack.on_scan, stack.on_plan,
                                             stack.control)

    def rec_odometry(odom):
        events.append(("odom", odom))
        on_odometry(odom)

    def rec_scan(scan):
        events.append(("scan", scan))
        on_scan(scan)

    def rec_plan(result):
        events.append(("plan", result, ref(stack._free)))
        on_plan(result)

    def rec_control(t):
        events.append(("control", t, ref(stack._free)))
        return control(t)

    stack.on_odometry, stack.on_scan, stack.on_plan, stack.control = (
        rec_odometry, rec_scan, rec_plan, rec_control)
    run.run()
    return {"path": path, "arm": arm, "duration": duration, "events": events, "maps": map_data}


def _outcome(cmd, state) -> bytes:
    """Every number of a control step's command and state, as exact bytes."""
    arrays = [np.asarray(a, dtype=np.float64).ravel() for a in (
        state.desired_velocity, state.attractor if state.attractor is not None else [],
        state.segment if state.segment is not None else [], state.field_points,
        state.field_vectors)]
    head = np.array([cmd.stamp, cmd.speed, cmd.steering_angle, cmd.acceleration,
                     cmd.steering_angle_velocity, state.stamp, state.lyapunov,
                     float(state.valid_reference), float(state.reversing)])
    return np.concatenate([head, *arrays]).tobytes() + state.arm.encode()


def replay(trace: dict, repeat: int) -> dict:
    """Replay the trace through a fresh controller and safety layer of the tree that is
    imported, ``repeat`` times; per pass the seconds spent in control steps (controller +
    safety filter) and in the safety layer's input checks; and the outcome of every step."""
    from sbamp_twin.messages import ControllerState, DriveCommand, Pose2D
    from sbamp_twin.planning.collision_map import CollisionMap
    from sbamp_twin.runtime.sim_runner import SimRun

    sc = _scenario(trace["path"], trace["arm"], trace["duration"])
    control_s, inputs_s, outcomes = [], [], []
    perf = time.perf_counter
    for _ in range(repeat + 1):  # the first pass loads the kernels: dropped
        stack = SimRun(sc).stack  # the run's own configuration and seeds
        controller, safety = stack.controller, stack.safety
        maps = [None if m is None else CollisionMap(m[0], m[1], m[2], Pose2D(*m[3]))
                for m in trace["maps"]]
        odom = None
        c_s = i_s = 0.0
        out = []
        for ev in trace["events"]:
            kind = ev[0]
            if kind == "control":
                t, free = ev[1], (None if ev[2] < 0 else maps[ev[2]])
                t0 = perf()
                if odom is None:
                    state = ControllerState(stamp=t, arm=stack.config.arm, valid_reference=False)
                    cmd = safety.filter(DriveCommand(t, 0.0, 0.0), t)
                else:
                    cmd, state = controller.compute(odom, free, t)
                    cmd = safety.filter(cmd, t)
                c_s += perf() - t0
                out.append(_outcome(cmd, state))
            elif kind == "odom":
                t0 = perf()
                if safety.on_odometry(ev[1]):
                    odom = ev[1]
                i_s += perf() - t0
            elif kind == "scan":
                t0 = perf()
                safety.on_scan(ev[1])
                i_s += perf() - t0
            else:  # the fits are the planner's side: not timed
                free = None if ev[2] < 0 else maps[ev[2]]
                controller.adopt_plan(controller.prepare_plan(ev[1]), free)
        control_s.append(c_s)
        inputs_s.append(i_s)
        outcomes = out
    return {"control_s": control_s[1:], "inputs_s": inputs_s[1:], "outcomes": outcomes}


def _tree_of(ref: str) -> Path:
    """A checkout of ``ref`` (commit-ish) in a temp folder kept between runs (its numba
    cache with it: only the first use compiles)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", ref], check=True,
                         capture_output=True, text=True).stdout.strip()
    dest = Path(tempfile.gettempdir()) / f"sbamp-bench-tree-{sha[:12]}"
    if not (dest / "sbamp_twin").is_dir():
        tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", sha], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
        os.replace(tmp, dest)
    return dest


def _replay_in(tree: Path, trace_file: Path, repeat: int) -> dict:
    """``replay`` in a fresh process that imports the package from ``tree``."""
    out = trace_file.with_suffix(f".{tree.name}.out")
    env = {**os.environ, "PYTHONPATH": str(tree)}
    subprocess.run([sys.executable, str(Path(__file__).resolve()), "_replay", str(trace_file),
                    str(out), "--repeat", str(repeat)], env=env, check=True)
    with out.open("rb") as f:
        return pickle.load(f)


def step_main(args: argparse.Namespace) -> None:
    scenarios = args.scenario or list(_STEP_DEFAULTS)
    print(f"control step (controller + safety filter) replayed from closed-loop traces, "
          f"{args.duration:g} s each, best of {args.rounds} x {args.repeat} passes"
          + (f"; baseline: {args.against}" if args.against else ""))
    with tempfile.TemporaryDirectory() as tmp:
        for path in scenarios:
            for arm in args.arms:
                trace = record_trace(path, arm, args.duration)
                trace_file = Path(tmp) / f"{Path(path).stem}-{arm}.pkl"
                with trace_file.open("wb") as f:
                    pickle.dump(trace, f, protocol=pickle.HIGHEST_PROTOCOL)
                # the trees alternate, a block of passes each, so a busy spell on the shared
                # machine does not fall on one tree only; the best pass of each is kept
                trees = [ROOT] + ([_tree_of(args.against)] if args.against else [])
                results: list[list[dict]] = [[] for _ in trees]
                for _ in range(args.rounds):
                    for i, tree in enumerate(trees):
                        results[i].append(_replay_in(tree, trace_file, args.repeat))
                ours, *rest = ([min(p for r in res for p in r[key]) for key in
                                ("control_s", "inputs_s")] for res in results)
                n = len(results[0][0]["outcomes"])
                line = (f"  {Path(path).stem:28s} {arm:17s} {n:5d} steps: "
                        f"{ours[0] / n * 1e6:7.1f} us/step, inputs {ours[1] / n * 1e6:6.1f} "
                        "us/step")
                if rest:
                    base = rest[0]
                    same = sum(a == b for a, b in zip(results[0][0]["outcomes"],
                                                      results[1][0]["outcomes"], strict=True))
                    line += (f" | baseline {base[0] / n * 1e6:7.1f} us/step, inputs "
                             f"{base[1] / n * 1e6:6.1f} | ratio {base[0] / ours[0]:4.2f}x, "
                             f"inputs {base[1] / ours[1]:4.2f}x | {same} of {n} steps identical")
                print(line, flush=True)
    if not args.rtf:
        return
    print(f"closed loop, recorders off, {args.duration:g} s, best of {args.repeat} runs "
          "(each in a fresh process, kernels loaded, after a 1 s warm-up; the trees "
          "alternate)")
    for path in args.rtf_scenario or list(_RTF_DEFAULTS):
        for arm in args.arms:
            ours, base = [], []
            for _ in range(args.repeat):
                ours.append(_rtf_in(ROOT, path, arm, args.duration))
                if args.against:
                    base.append(_rtf_in(_tree_of(args.against), path, arm, args.duration))
            line = f"  {path:28s} {arm:17s} RTF {max(ours):5.1f}x"
            if base:
                line += (f" | baseline {max(base):5.1f}x | ratio {max(ours) / max(base):4.2f}x"
                         f" ({(1.0 / max(base) - 1.0 / max(ours)) * 1e3:+.1f} ms wall per "
                         "sim second saved)")
            print(line, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what")
    fp = sub.add_parser("fit", help="SEDS fit and query against the authors' recipe")
    fp.add_argument("--segments", type=int, default=30, help="random segments")
    fp.add_argument("--seed", type=int, default=0, help="seed of the random segments")
    fp.add_argument("--repeat", type=int, default=3, help="fits per segment, best kept")
    sp = sub.add_parser("step", help="the closed loop's control step against a revision")
    sp.add_argument("--against", default=None,
                    help="git revision to compare with (e.g. main, HEAD~3); none: ours only")
    sp.add_argument("--scenario", action="append", default=None,
                    help=f"scenario file (repeatable; default {', '.join(_STEP_DEFAULTS)})")
    sp.add_argument("--arms", nargs="+", default=["sbamp", "rrt_pure_pursuit"],
                    help="arms to run")
    sp.add_argument("--duration", type=float, default=20.0, help="sim seconds per trace")
    sp.add_argument("--repeat", type=int, default=5,
                    help="timed replay passes per process (best kept); closed-loop runs")
    sp.add_argument("--rounds", type=int, default=2,
                    help="replay processes per tree, the trees alternating")
    sp.add_argument("--rtf", action="store_true",
                    help="also time whole closed-loop runs (real-time factor) in both trees")
    sp.add_argument("--rtf-scenario", action="append", default=None,
                    help=f"scenario for --rtf (repeatable; track:NAME drives a track; "
                         f"default {', '.join(_RTF_DEFAULTS)})")
    tp = sub.add_parser("_rtf")  # internal: one closed-loop run's RTF, in its own process
    tp.add_argument("path")
    tp.add_argument("arm")
    tp.add_argument("duration", type=float)
    rp = sub.add_parser("_replay")  # internal: one tree's replay, in its own process
    rp.add_argument("trace", type=Path)
    rp.add_argument("out", type=Path)
    rp.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    if args.what == "_rtf":
        print(closed_loop_rtf(args.path, args.arm, args.duration))
        return
    if args.what == "_replay":
        with args.trace.open("rb") as f:
            result = replay(pickle.load(f), args.repeat)
        with args.out.open("wb") as f:
            pickle.dump(result, f)
        return
    if args.what in (None, "step"):
        step_main(args if args.what else sp.parse_args([]))
    if args.what in (None, "fit"):
        fit_main(args if args.what else fp.parse_args([]))


if __name__ == "__main__":
    main()
