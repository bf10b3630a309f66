"""What each recorded stream costs, and what recording costs inside one run (for
``bench_recording``).

``stream_costs`` replays the recorder calls of one recorded run (captured once, so the
stack does not run again) into fresh recorders that receive only one stream at a time
(begin, set_time and close always) and returns, per stream, the CPU time of the thread that
called the recorder (the tick loop's thread: what a run waits for), the CPU time of all the
process's threads and of its recording writer process (where the batches are encoded,
compressed and written, ``writer_process_cpu``) and the bytes each stream adds to the
files. ``recording_cpu_split`` times the pieces of one recorded run that only recording
costs.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import os
import pickle
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import sbamp_twin.runtime.sim_runner as sim_runner
from sbamp_twin.recording.base import MultiRecorder, Recorder
from sbamp_twin.scenario import Scenario, load_scenario


def scenario_with(path: Path, duration: float, *, rerun: bool, mcap: bool,
                  full_rate: bool = False, writer: str = "process") -> Scenario:
    """The scenario at ``path``, ``duration`` s long (not stopping at a track's end), with
    the recorders asked for, writing their files where ``writer`` says."""
    sc = load_scenario(path)
    record = {**sc.record.model_dump(), "rerun": rerun, "mcap": mcap, "full_rate": full_rate,
              "writer": writer}
    return sc.with_overrides(duration_s=duration, stop_at_end=False, record=record)


def writer_process_cpu() -> float:
    """CPU seconds used so far by this process's recording writer process (0 if none)."""
    from sbamp_twin.recording import writer_host

    host = writer_host._HOST
    if host is None or host.proc.poll() is not None:
        return 0.0
    try:
        fields = Path(f"/proc/{host.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


class LoopClock:
    """Adds up the seconds spent opening recorders and in ``SimRun.run`` (the tick loop, the
    recorders' close included): wall, CPU of all the process's threads and of its
    recording writer process (``cpu``) and CPU of the calling thread (``main``: the tick
    loop's own; the Rerun SDK's threads and the writer process run beside it). Loading the
    track and the world, the same with or without recorders, stays out."""

    def __init__(self) -> None:
        self.wall = self.cpu = self.main = 0.0
        self._patched: list[tuple[Any, str, Any]] = []

    def _timed(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            w0, m0 = time.perf_counter(), time.thread_time()
            c0 = time.process_time() + writer_process_cpu()
            try:
                return fn(*args, **kwargs)
            finally:
                self.wall += time.perf_counter() - w0
                self.cpu += time.process_time() + writer_process_cpu() - c0
                self.main += time.thread_time() - m0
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


def recording_cpu_split(scenario_path: Path, duration: float) -> dict[str, float]:
    """Main-thread CPU seconds of one run with both recorders, split into what only
    recording costs: inside the recorders (``recorders``), building the grid messages they
    keep (``grid_messages``, the mapper's ``message``) and sampling the DS field for them
    (``ds_field``, the controller's ``sample_field``); ``loop`` is the whole tick loop's
    main-thread CPU and ``loop_all`` its CPU on all threads."""
    from sbamp_twin.controllers.sbamp import SbampController

    spent = {"recorders": 0.0, "grid_messages": 0.0, "ds_field": 0.0}
    calls = {"recorders": 0}
    clock = time.thread_time

    def timed(key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            c0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += clock() - c0
        return wrapper

    class TimedRecorder:
        """Time inside the recorder, less the grid builds it asks for (counted apart)."""

        def __init__(self, inner: Recorder) -> None:
            self.inner = inner

        def __getattr__(self, name: str) -> Any:
            method = getattr(self.inner, name)

            def call(*args: Any) -> None:  # cached on the instance below: built once per name
                if name == "log_grid_from":
                    args = (timed("grid_messages", args[0]),)
                c0, built = clock(), spent["grid_messages"]
                try:
                    method(*args)
                finally:
                    spent["recorders"] += clock() - c0 - (spent["grid_messages"] - built)
                    calls["recorders"] += 1
            setattr(self, name, call)
            return call

    original_field = SbampController.sample_field
    original_open = sim_runner.open_recorders
    SbampController.sample_field = timed("ds_field", original_field)  # type: ignore
    sim_runner.open_recorders = lambda *a, **k: TimedRecorder(  # type: ignore
        timed("recorders", original_open)(*a, **k))
    try:
        sc = scenario_with(Path(scenario_path), duration, rerun=True, mcap=True)
        with tempfile.TemporaryDirectory() as d, LoopClock() as loop:
            gc.collect()
            sim_runner.run_scenario(sc, Path(d), record=None)
    finally:
        SbampController.sample_field = original_field  # type: ignore
        sim_runner.open_recorders = original_open
    # what reading the clock adds to each timed call, measured here and taken off
    spent["recorders"] -= calls["recorders"] * clock_bias(clock)
    return {**spent, "loop": loop.main, "loop_all": loop.cpu}


def clock_bias(clock: Callable[[], float], n: int = 50_000) -> float:
    """Seconds that ``c0 = clock(); f(); clock() - c0`` reports for an ``f`` doing nothing."""
    def nothing() -> None:
        return None

    total = 0.0
    for _ in range(n):
        c0 = clock()
        nothing()
        total += clock() - c0
    return total / n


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
    sc = scenario_with(scenario_path, duration, rerun=True, mcap=True)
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
    return dataclasses.replace(plan, tree_edges=np.zeros((0, 2, 2)))


def _no_field(args: tuple) -> tuple:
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
COSTS = ("main_s", "all_s")  # CPU seconds: the calling thread's, all threads'


def replay(calls: list[tuple[str, tuple]], make: Callable[[Path], Recorder],
           methods: tuple[str, ...] | None, change: Callable[[tuple], tuple] | None
           ) -> tuple[float, float, float, float]:
    """(main-thread CPU s, CPU s of all threads and the writer process, MB rrd, MB mcap) of
    a recorder fed ``calls`` filtered to ``methods`` (None: all), opening and closing it
    included."""
    keep = [(n, change(a) if change and n in (methods or ()) else a) for n, a in calls
            if methods is None or n in ALWAYS or n in methods]
    keep = [(n, (lambda _stamp, g=a[0]: g,) if n == "log_grid_from" else a) for n, a in keep]
    with tempfile.TemporaryDirectory() as d:
        gc.collect()
        c0, m0 = time.process_time() + writer_process_cpu(), time.thread_time()
        rec = make(Path(d))
        for name, args in keep:
            getattr(rec, name)(*args)
        rec.close()
        main = time.thread_time() - m0
        cpu = time.process_time() + writer_process_cpu() - c0
        mb = [(Path(d) / f).stat().st_size / 1e6 if (Path(d) / f).exists() else 0.0
              for f in ("recording.rrd", "run.mcap")]
    return main, cpu, mb[0], mb[1]


def recorder_factories(full_rate: bool = False, writer: str = "process"
                       ) -> dict[str, Callable[[Path], Recorder]]:
    from sbamp_twin.recording.mcap import McapRecorder
    from sbamp_twin.recording.rerun import RerunRecorder

    def rerun(d: Path) -> Recorder:
        return RerunRecorder(d / "recording.rrd", full_rate=full_rate, writer=writer)

    def mcap(d: Path) -> Recorder:
        return McapRecorder(d / "run.mcap", full_rate=full_rate, writer=writer)

    return {"rerun": rerun, "mcap": mcap,
            "both": lambda d: MultiRecorder([rerun(d), mcap(d)])}


def stream_costs(scenario_path: Path, duration: float, repeats: int = 3,
                 full_rate: bool = False) -> dict[str, dict[str, float]]:
    """{stream: {rerun_main_s, rerun_all_s, mcap_main_s, mcap_all_s, rrd_mb, mcap_mb}} from
    replays of one run's calls (the least of ``repeats`` replays); the "empty" row (begin and
    close only) is subtracted from every stream, "all" is the whole run's calls."""
    calls = capture_calls(scenario_path, duration)
    makers = recorder_factories(full_rate)
    rows: dict[str, dict[str, float]] = {}
    plan = {"empty": ((), None), **STREAMS, "all": (None, None)}
    for name, (methods, change) in plan.items():
        row: dict[str, float] = {}
        for which in ("rerun", "mcap"):
            best = [math.inf, math.inf, 0.0, 0.0]
            for _ in range(repeats):
                r = replay(calls, makers[which], methods, change)
                best = [min(best[0], r[0]), min(best[1], r[1]), r[2], r[3]]
            row[f"{which}_main_s"], row[f"{which}_all_s"] = best[0], best[1]
            row["rrd_mb" if which == "rerun" else "mcap_mb"] = best[2 if which == "rerun" else 3]
        rows[name] = row
    empty = rows.pop("empty")
    for name in list(rows):
        if name != "all":
            rows[name] = {k: v - empty[k] for k, v in rows[name].items()}
    for name, base in DIFFERENCE.items():
        rows[name] = {k: v - rows[base][k] for k, v in rows[name].items()}
    return rows


def print_stream_costs(name: str, duration: float, repeats: int, full_rate: bool,
                       path: Path) -> None:
    recording_cpu_split(path, 1.0)  # warm-up: the recorders' lazy imports, first calls
    split = recording_cpu_split(path, duration)
    loop, loop_all = split.pop("loop"), split.pop("loop_all")
    print(f"\nmain-thread CPU of recording, {name} (one run with both recorders, {duration:.0f} s; "
          f"tick loop {loop:.2f} s main thread, {loop_all:.2f} s all threads): "
          + ", ".join(f"{k.replace('_', ' ')} {v:.3f} s ({v / loop:.1%})"
                      for k, v in split.items()))
    rows = stream_costs(path, duration, repeats=repeats, full_rate=full_rate)
    per = 1e3 / duration
    print(f"\nper stream, {name} (replayed calls; ms of CPU per sim second on the calling "
          "thread / on all threads and the writer process; kB added to the file per sim "
          "second)")
    print(f"{'stream':<28}{'rerun main':>11}{'all':>7}{'mcap main':>11}{'all':>7}"
          f"{'rrd kB':>8}{'mcap kB':>8}")
    for stream, row in rows.items():
        label = "all (open, close too)" if stream == "all" else stream
        print(f"{label:<28}{row['rerun_main_s'] * per:11.2f}{row['rerun_all_s'] * per:7.2f}"
              f"{row['mcap_main_s'] * per:11.2f}{row['mcap_all_s'] * per:7.2f}"
              f"{row['rrd_mb'] * per:8.1f}{row['mcap_mb'] * per:8.1f}")
    print(f"(the tick loop: {loop * per:.1f} ms main-thread CPU per sim second)")
