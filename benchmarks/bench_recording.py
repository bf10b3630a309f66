"""What recording costs inside real runs: wall time against recorders off, MB per sim second,
and what each stream costs.

Issue 14's budget: recording at <= 10% of a run's wall time and <= 0.15 MB per simulated
second (recording.rrd + run.mcap) by default. Per track (the straightaway demo, the indoor
loop, and an imported ring hallway of ~3,900 wall boxes, ``bench_sim.ring_map``) SBAMP runs
with recorders off, Rerun only, MCAP only and both, interleaved in one process (the machine
is shared: each ratio is the median over ``--repeats`` rounds of a run against the same
round's run with recorders off). Timed: the tick loop (the recorders' close included) and
opening the recorders, in wall time and in CPU time of all the process's threads (the
Rerun SDK encodes in its own; CPU time is the steadier number on a loaded machine); the
runtime's own work for recording (building the grid messages the recorders keep, sampling
the DS field) is included; loading the map, the same either way, is not. The CPU split
times those pieces inside one recorded run.

The stream table replays the recorder calls of one recorded run (captured once, so the
stack does not run again) into fresh recorders that receive only one stream at a time
(begin, set_time and close always), and prints the CPU time inside the recorders and the bytes
each stream adds to the files. ``recording_cost(scenario_path, duration)`` is the
measurement of one track as a dict, for ``bench_stack``.

    python benchmarks/bench_recording.py [--duration 20] [--repeats 5] [--tracks ...]
                                         [--streams straightaway] [--full-rate]
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import pickle
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_sim import ring_map

import sbamp_twin.runtime.sim_runner as sim_runner
from sbamp_twin.metrics import without_wall_clock
from sbamp_twin.recording.base import MultiRecorder, Recorder
from sbamp_twin.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
BUDGET_WALL = 0.10  # issue 14: recording <= 10% of a run's wall time
BUDGET_MB_PER_S = 0.15  # ... and <= 0.15 MB per simulated second
RING_R = 40.0  # ring hallway centre radius (m): ~3,900 wall boxes


def ring_scenario(directory: Path, r_mid: float = RING_R) -> Path:
    """A scenario of SBAMP driving the imported ring hallway (a big imported map)."""
    xml = ring_map(directory, r_mid=r_mid)
    a = np.linspace(0.0, 2.0 * math.pi, 720, endpoint=False)
    line = np.column_stack((r_mid * np.cos(a), r_mid * np.sin(a), np.ones(720), np.ones(720)))
    np.savetxt(xml.with_suffix(".csv"), line, delimiter=",", fmt="%.4f",
               header="x_m,y_m,w_tr_right_m,w_tr_left_m")
    path = directory / "ring_scenario.yaml"
    path.write_text(
        "name: ring\ntrack: " + str(xml) + "\narm: sbamp\nduration_s: 40.0\nseed: 0\n"
        f"nominal_speed: 1.0\nstart: {{x: {r_mid}, y: 0.0, theta: {0.5 * math.pi}}}\n"
        "record: {rerun: true, mcap: true}\n"
    )
    return path


TRACKS: dict[str, Callable[[Path], Path]] = {
    "straightaway": lambda d: ROOT / "scenarios" / "straightaway.yaml",
    "indoor_loop": lambda d: ROOT / "scenarios" / "exp3_loop_disturbances.yaml",
    "ring": ring_scenario,
}


def _scenario(path: Path, duration: float, *, rerun: bool, mcap: bool,
              full_rate: bool = False) -> Scenario:
    sc = load_scenario(path)
    record = {**sc.record.model_dump(), "rerun": rerun, "mcap": mcap, "full_rate": full_rate}
    return sc.with_overrides(duration_s=duration, stop_at_end=False, record=record)


CONFIGS = {"off": (False, False), "rerun": (True, False), "mcap": (False, True),
           "both": (True, True)}


class LoopClock:
    """Adds up wall and CPU seconds (all threads of this process) spent opening recorders
    and in ``SimRun.run`` (the tick loop, the recorders' close included): loading the
    track and the world, the same with or without recorders, stays out. CPU time is the
    steadier measure on a shared machine (other processes' load hardly changes it)."""

    def __init__(self) -> None:
        self.wall = self.cpu = 0.0
        self._patched: list[tuple[Any, str, Any]] = []

    def _timed(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            w0, c0 = time.perf_counter(), time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.wall += time.perf_counter() - w0
                self.cpu += time.process_time() - c0
        return timed

    def __enter__(self) -> LoopClock:
        for owner, name in ((sim_runner, "open_recorders"), (sim_runner.SimRun, "run")):
            original = getattr(owner, name)
            self._patched.append((owner, name, original))
            setattr(owner, name, self._timed(original))
        return self

    def __exit__(self, *exc: object) -> None:
        for owner, name, original in self._patched:
            setattr(owner, name, original)


def recording_cost(scenario_path: str | Path, duration: float = 20.0, *, repeats: int = 5,
                   full_rate: bool = False) -> dict[str, float]:
    """One scenario run ``duration`` s with recorders off / Rerun / MCAP / both, in
    ``repeats`` rounds of one run each (see ``LoopClock`` for what is timed), the order
    reversed every other round so that a drifting load hits all alike.

    Returns per configuration (off, rerun, mcap, both) the best wall and CPU seconds
    (``off_wall_s``, ``off_cpu_s``, ...), how much more each recorded run took than off
    (``both_wall``, ``both_cpu``, ...: 0.1 = 10% more; the median over rounds of the ratio
    to the same round's run with recorders off), MB per simulated second (``rrd_mb_per_s``,
    ``mcap_mb_per_s``, ``mb_per_s``) and ``metrics_equal`` (1.0 when every recorded run's
    metrics, wall-clock keys aside, equal the unrecorded run's)."""
    times: dict[str, list[tuple[float, float]]] = {k: [] for k in CONFIGS}
    sizes = {"rrd": 0.0, "mcap": 0.0}
    metrics: dict[str, dict[str, Any]] = {}
    for i in range(repeats):
        for label in list(CONFIGS)[:: 1 if i % 2 == 0 else -1]:
            rerun, mcap = CONFIGS[label]
            sc = _scenario(Path(scenario_path), duration, rerun=rerun, mcap=mcap,
                           full_rate=full_rate)
            with tempfile.TemporaryDirectory() as d:
                gc.collect()
                with LoopClock() as clock:
                    res = sim_runner.run_scenario(sc, Path(d), record=None)
                times[label].append((clock.wall, clock.cpu))
                if label == "both":
                    sizes = {k: (Path(d) / f).stat().st_size / 1e6
                             for k, f in (("rrd", "recording.rrd"), ("mcap", "run.mcap"))}
            metrics[label] = without_wall_clock(res.metrics)
    sim_s = float(metrics["off"].get("duration_s", duration))
    out: dict[str, float] = {}
    off = np.asarray(times["off"])
    for k, rows in times.items():
        a = np.asarray(rows)
        out[f"{k}_wall_s"], out[f"{k}_cpu_s"] = a.min(axis=0).tolist()
        if k != "off":
            out[f"{k}_wall"], out[f"{k}_cpu"] = (np.median(a / off, axis=0) - 1.0).tolist()
    out["sim_s"] = sim_s
    out["rrd_mb_per_s"] = sizes["rrd"] / sim_s
    out["mcap_mb_per_s"] = sizes["mcap"] / sim_s
    out["mb_per_s"] = (sizes["rrd"] + sizes["mcap"]) / sim_s
    out["metrics_equal"] = float(all(m == metrics["off"] for m in metrics.values()))
    return out


def recording_cpu_split(scenario_path: str | Path, duration: float = 20.0) -> dict[str, float]:
    """CPU seconds of one run with both recorders, split into what only recording costs:
    inside the recorders (``recorders``), building the grid messages they keep
    (``grid_messages``, the mapper's ``message``) and sampling the DS field for them
    (``ds_field``, the controller's ``sample_field``); ``loop`` is the whole tick loop."""
    from sbamp_twin.controllers.sbamp import SbampController

    spent = {"recorders": 0.0, "grid_messages": 0.0, "ds_field": 0.0}

    def timed(key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            c0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += time.process_time() - c0
        return wrapper

    class TimedRecorder:
        """Time inside the recorder, less the grid builds it asks for (counted apart)."""

        def __init__(self, inner: Recorder) -> None:
            self.inner = inner

        def __getattr__(self, name: str) -> Any:
            method = getattr(self.inner, name)

            def call(*args: Any) -> None:
                if name == "log_grid_from":
                    args = (timed("grid_messages", args[0]),)
                c0, built = time.process_time(), spent["grid_messages"]
                try:
                    method(*args)
                finally:
                    spent["recorders"] += (time.process_time() - c0
                                           - (spent["grid_messages"] - built))
            return call

    original_field = SbampController.sample_field
    original_open = sim_runner.open_recorders
    SbampController.sample_field = timed("ds_field", original_field)  # type: ignore
    sim_runner.open_recorders = lambda *a, **k: TimedRecorder(  # type: ignore
        timed("recorders", original_open)(*a, **k))
    try:
        sc = _scenario(Path(scenario_path), duration, rerun=True, mcap=True)
        with tempfile.TemporaryDirectory() as d, LoopClock() as clock:
            gc.collect()
            sim_runner.run_scenario(sc, Path(d), record=None)
    finally:
        SbampController.sample_field = original_field  # type: ignore
        sim_runner.open_recorders = original_open
    return {**spent, "loop": clock.cpu}


# ---------------------------------------------------------------------- streams


class Capture:
    """A recorder that keeps every call (arguments pickled: later calls cannot alter them)."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, bytes]] = []
        self.t = 0.0

    def set_time(self, t: float, step: int) -> None:
        self.t = t
        self.calls.append(("set_time", pickle.dumps((t, step), protocol=5)))

    def log_grid_from(self, make: Callable[[float], Any]) -> None:
        # every grid offered, built now (a replay hands each back through a lambda)
        self.calls.append(("log_grid_from", pickle.dumps((make(self.t),), protocol=5)))

    def __getattr__(self, name: str) -> Callable[..., None]:
        if name.startswith("__"):
            raise AttributeError(name)

        def keep(*args: object) -> None:
            self.calls.append((name, pickle.dumps(args, protocol=5)))

        return keep


def capture_calls(scenario_path: Path, duration: float) -> list[tuple[str, tuple]]:
    sc = _scenario(scenario_path, duration, rerun=True, mcap=True)
    cap = Capture()
    original = sim_runner.open_recorders
    sim_runner.open_recorders = lambda *a, **k: cap  # type: ignore[assignment]
    try:
        with tempfile.TemporaryDirectory() as d:
            sim_runner.run_scenario(sc, Path(d), record=None)
    finally:
        sim_runner.open_recorders = original
    return [(name, pickle.loads(args)) for name, args in cap.calls]


def _no_tree(plan: Any) -> Any:
    import dataclasses
    return dataclasses.replace(plan, tree_edges=np.zeros((0, 2, 2)))


def _no_field(args: tuple) -> tuple:
    import dataclasses
    cmd, state = args
    return cmd, dataclasses.replace(state, field_points=np.zeros((0, 2)),
                                    field_vectors=np.zeros((0, 2)))


# stream -> (methods passed through, argument filter or None)
STREAMS: dict[str, tuple[tuple[str, ...], Callable[[tuple], tuple] | None]] = {
    "scans": (("log_scan",), None),
    "grids": (("log_grid_from", "log_grid"), None),
    "plans (path, goal, stats)": (("log_plan",), lambda a: (_no_tree(a[0]),)),
    "RRT* trees": (("log_plan",), None),  # minus the row above
    "commands": (("log_command",), _no_field),
    "DS fields": (("log_command",), None),  # minus the row above
    "odometry / tf": (("log_odometry",), None),
    "truth, trail": (("log_truth",), None),
    "scalars": (("log_scalars",), None),
    "waypoints, events": (("log_waypoint", "log_event", "log_obstacles"), None),
}
DIFFERENCE = {"RRT* trees": "plans (path, goal, stats)", "DS fields": "commands"}
ALWAYS = ("begin", "set_time", "close")


def replay(calls: list[tuple[str, tuple]], make: Callable[[Path], Recorder],
           methods: tuple[str, ...] | None, change: Callable[[tuple], tuple] | None
           ) -> tuple[float, float, float]:
    """(CPU seconds inside the recorder, MB rrd, MB mcap) for ``calls`` filtered to
    ``methods`` (None: all)."""
    keep = [(n, change(a) if change and n in (methods or ()) else a) for n, a in calls
            if methods is None or n in ALWAYS or n in methods]
    keep = [(n, (lambda _stamp, g=a[0]: g,) if n == "log_grid_from" else a) for n, a in keep]
    with tempfile.TemporaryDirectory() as d:
        gc.collect()
        t0 = time.process_time()  # all threads: the rerun SDK encodes in its own
        rec = make(Path(d))
        for name, args in keep:
            getattr(rec, name)(*args)
        rec.close()
        dt = time.process_time() - t0
        mb = [(Path(d) / f).stat().st_size / 1e6 if (Path(d) / f).exists() else 0.0
              for f in ("recording.rrd", "run.mcap")]
    return dt, mb[0], mb[1]


def recorder_factories(full_rate: bool = False) -> dict[str, Callable[[Path], Recorder]]:
    from sbamp_twin.recording.mcap import McapRecorder
    from sbamp_twin.recording.rerun import RerunRecorder
    return {
        "rerun": lambda d: RerunRecorder(d / "recording.rrd", full_rate=full_rate),
        "mcap": lambda d: McapRecorder(d / "run.mcap", full_rate=full_rate),
        "both": lambda d: MultiRecorder([RerunRecorder(d / "recording.rrd", full_rate=full_rate),
                                         McapRecorder(d / "run.mcap", full_rate=full_rate)]),
    }


def stream_costs(scenario_path: Path, duration: float, repeats: int = 2,
                 full_rate: bool = False) -> dict[str, dict[str, float]]:
    """{stream: {rerun_s, mcap_s, rrd_mb, mcap_mb}} from replays of one run's calls; the
    "empty" row (begin and close only) is subtracted from every stream, "all" is the run."""
    calls = capture_calls(scenario_path, duration)
    makers = recorder_factories(full_rate)
    rows: dict[str, dict[str, float]] = {}
    plan = {"empty": ((), None), **STREAMS, "all": (None, None)}
    for name, (methods, change) in plan.items():
        row: dict[str, float] = {}
        for which in ("rerun", "mcap"):
            best = (math.inf, 0.0, 0.0)
            for _ in range(repeats):
                r = replay(calls, makers[which], methods, change)
                best = min(best, r)
            row[f"{which}_s"] = best[0]
            row["rrd_mb" if which == "rerun" else "mcap_mb"] = best[1 if which == "rerun" else 2]
        rows[name] = row
    empty = rows.pop("empty")
    for name in list(rows):
        rows[name] = {k: v - empty[k] for k, v in rows[name].items()}
    for name, base in DIFFERENCE.items():
        rows[name] = {k: v - rows[base][k] for k, v in rows[name].items()}
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="sim seconds per run")
    ap.add_argument("--repeats", type=int, default=5,
                    help="rounds (ratios: median over rounds; times: best)")
    ap.add_argument("--tracks", nargs="*", default=list(TRACKS), choices=list(TRACKS))
    ap.add_argument("--streams", nargs="*", default=["straightaway"], choices=list(TRACKS),
                    help="tracks whose per-stream costs are printed")
    ap.add_argument("--full-rate", action="store_true", help="record every sample")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} (2 cores, shared); "
          f"{'full rate' if args.full_rate else 'default rates'}")
    with tempfile.TemporaryDirectory() as tmp:
        paths = {name: TRACKS[name](Path(tmp)) for name in set(args.tracks) | set(args.streams)}
        # warm-up: imports, numba caches, the rerun SDK, the ROS typestore
        warm = _scenario(paths[(args.tracks or args.streams)[0]], 1.0, rerun=True, mcap=True)
        sim_runner.run_scenario(warm, Path(tmp) / "warm", record=None)
        print(f"\n{args.duration:.0f} s of sim per run, {args.repeats} interleaved rounds; "
              f"budget: <= {BUDGET_WALL:.0%} more time, <= {BUDGET_MB_PER_S} MB per sim s")
        print("more wall time / more CPU time than recorders off in the same round (median; "
              "the tick loop and opening the recorders)")
        print(f"{'track':<14}{'off s':>7}{'rerun':>14}{'mcap':>14}{'both':>14}"
              f"{'rrd MB/s':>10}{'mcap MB/s':>11}{'sum MB/s':>10}{'metrics':>9}")
        for name in args.tracks:
            r = recording_cost(paths[name], args.duration, repeats=args.repeats,
                               full_rate=args.full_rate)
            cells = "".join(f"{r[k + '_wall']:7.1%}{r[k + '_cpu']:7.1%}"
                            for k in ("rerun", "mcap", "both"))
            print(f"{name:<14}{r['off_wall_s']:7.2f}{cells}{r['rrd_mb_per_s']:10.3f}"
                  f"{r['mcap_mb_per_s']:11.3f}{r['mb_per_s']:10.3f}"
                  f"{'same' if r['metrics_equal'] else 'DIFFER':>9}")
        for name in args.streams:
            split = recording_cpu_split(paths[name], args.duration)
            loop = split.pop("loop")
            print(f"\nCPU of recording, {name} (one run with both recorders; tick loop "
                  f"{loop:.2f} s CPU): "
                  + ", ".join(f"{k.replace('_', ' ')} {v:.3f} s ({v / loop:.1%})"
                              for k, v in split.items()))
            rows = stream_costs(paths[name], args.duration, repeats=args.repeats,
                                full_rate=args.full_rate)
            total = rows["all"]
            print(f"\nper stream, {name} ({args.duration:.0f} s; replayed calls, CPU time inside "
                  "the recorder, bytes added to the file; per sim second)")
            print(f"{'stream':<28}{'rerun ms':>9}{'mcap ms':>9}{'rrd kB':>9}{'mcap kB':>9}")
            for stream, row in rows.items():
                if stream == "all":
                    continue
                print(f"{stream:<28}{row['rerun_s'] * 1e3 / args.duration:9.2f}"
                      f"{row['mcap_s'] * 1e3 / args.duration:9.2f}"
                      f"{row['rrd_mb'] * 1e3 / args.duration:9.1f}"
                      f"{row['mcap_mb'] * 1e3 / args.duration:9.1f}")
            print(f"{'all together':<28}{total['rerun_s'] * 1e3 / args.duration:9.2f}"
                  f"{total['mcap_s'] * 1e3 / args.duration:9.2f}"
                  f"{total['rrd_mb'] * 1e3 / args.duration:9.1f}"
                  f"{total['mcap_mb'] * 1e3 / args.duration:9.1f}")


if __name__ == "__main__":
    main()
