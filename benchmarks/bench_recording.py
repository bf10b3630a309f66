"""What recording costs inside real runs: time against recorders off, MB per sim second,
and what each stream costs.

Issue 14's budget: recording at <= 10% of a run's wall time and <= 0.15 MB per simulated
second (recording.rrd + run.mcap) by default. Per track (the straightaway demo, the indoor
loop, and an imported ring hallway of ~3,900 wall boxes, ``bench_sim.ring_map``) SBAMP runs
with recorders off, Rerun only, MCAP only and both (written by the writer process, the
default), both written in the run's own thread ("inline"), and, with ``--configs
off-again``, the unrecorded run once more (an A/A control: its ratio is the machine's
noise). Every run is a fresh process
(a short warm-up run of the same configuration first: imports, numba caches, the Rerun SDK,
the ROS typestore, the writer process), so no run inherits another's threads, heap or
caches; the configurations are interleaved in rounds, the order reversed every other round,
so that a drifting load hits all alike. Each ratio is a run against the same round's run
with recorders off; the table prints the median and the spread (min..max) over the rounds,
and each configuration's best run against the best unrecorded one (noise only adds time).
Timed: the tick loop (the recorders' close included) and opening the recorders, as wall
time, CPU of all the process's threads and of its writer process (the Rerun SDK and the
writer encode there) and CPU of the main thread (the tick loop's: what recording adds to it
is what a run waits for on a busy machine). The runtime's own work for recording (building
the grid messages the recorders keep, sampling the DS field) is included; loading the map,
the same either way, is not. A last line per track times the recorders' own calls inside
recorded runs (fresh processes, call by call, the clock's own cost taken off): a share of
the same run's tick loop, so it stays steady when other processes slow the machine down,
where the wall-time ratios swing by tens of percent.

The stream table (``recording_streams``) replays the recorder calls of one recorded run into
fresh recorders that receive one stream at a time. ``recording_cost(scenario_path,
duration)`` is the measurement of one track as a dict, for ``bench_stack``.

    python benchmarks/bench_recording.py [--duration 120] [--repeats 5] [--tracks ...]
                                         [--streams indoor_loop] [--full-rate]
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_sim import ring_map
from recording_streams import LoopClock, print_stream_costs, recording_cpu_split, scenario_with

ROOT = Path(__file__).resolve().parents[1]
BUDGET_WALL = 0.10  # issue 14: recording <= 10% of a run's wall time
BUDGET_MB_PER_S = 0.15  # ... and <= 0.15 MB per simulated second
RING_R = 40.0  # ring hallway centre radius (m): ~3,900 wall boxes
# Sim seconds per run by default: long enough that the recorders' share is steady (a 20 s
# run is ~1 s of wall time, which the shared machine's load swings by 10-20%); the 40 m
# straightaway ends at ~36 s, so it runs its own length.
DEFAULT_DURATION = {"straightaway": 36.0, "indoor_loop": 120.0, "ring": 120.0}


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
# (rerun, mcap, where the files are written): "inline" is both, in the run's own thread
CONFIGS = {"off": (False, False, "process"), "rerun": (True, False, "process"),
           "mcap": (False, True, "process"), "both": (True, True, "process"),
           "inline": (True, True, "inline"),
           # an A/A control: the unrecorded run again, in its own slot of each round; its
           # ratio to "off" is what this machine's noise alone makes of a ratio
           "off-again": (False, False, "process")}
MEASURES = ("wall", "cpu", "main")  # wall time, CPU of all threads, CPU of the main thread


def one_run(scenario_path: Path, duration: float, config: str, full_rate: bool = False,
            warm_up_s: float = 1.0) -> dict[str, Any]:
    """One timed run in this process (after a ``warm_up_s`` run of the same configuration):
    {wall, cpu, main (s), rrd_mb, mcap_mb, metrics (wall-clock keys aside)}."""
    import sbamp_twin.runtime.sim_runner as sim_runner
    from sbamp_twin.metrics import without_wall_clock

    rerun, mcap, writer = CONFIGS[config]
    with tempfile.TemporaryDirectory() as d:
        if warm_up_s > 0:
            warm = scenario_with(scenario_path, warm_up_s, rerun=rerun, mcap=mcap,
                                 full_rate=full_rate, writer=writer)
            sim_runner.run_scenario(warm, Path(d) / "warm", record=None)
        sc = scenario_with(scenario_path, duration, rerun=rerun, mcap=mcap, full_rate=full_rate,
                           writer=writer)
        gc.collect()
        with LoopClock() as clock:
            res = sim_runner.run_scenario(sc, Path(d) / "run", record=None)
        sizes = {k: ((Path(d) / "run" / f).stat().st_size / 1e6
                     if (Path(d) / "run" / f).exists() else 0.0)
                 for k, f in (("rrd_mb", "recording.rrd"), ("mcap_mb", "run.mcap"))}
    return {"wall": clock.wall, "cpu": clock.cpu, "main": clock.main, **sizes,
            "metrics": without_wall_clock(res.metrics)}


def run_in_child(scenario_path: Path, duration: float, config: str,
                 full_rate: bool = False) -> dict[str, Any]:
    """``one_run`` in a fresh Python process (this file with ``--child``); config "split":
    ``recording_cpu_split`` of a run with both recorders instead."""
    job = {"scenario": str(scenario_path), "duration": duration, "config": config,
           "full_rate": full_rate}
    out = subprocess.run([sys.executable, __file__, "--child", json.dumps(job)],
                         capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"{config} run of {scenario_path} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def recording_cost(scenario_path: str | Path, duration: float = 120.0, *, repeats: int = 5,
                   full_rate: bool = False,
                   configs: tuple[str, ...] = ("rerun", "mcap", "both", "inline")
                   ) -> dict[str, float]:
    """One scenario run ``duration`` s with recorders off / Rerun / MCAP / both, in
    ``repeats`` interleaved rounds of one fresh process per run (see the module doc).

    Returns per configuration (off, rerun, mcap, both, inline, off-again) the least wall,
    all-thread CPU and main-thread CPU seconds (``off_wall_s``, ``off_cpu_s``,
    ``off_main_s``, ...), and per recorded configuration and measure how much more it took
    than off in the same round (0.1 = 10% more): the median (``both_wall``, ``both_cpu``,
    ``both_main``, ...) and the least and most over rounds (``both_wall_min``,
    ``both_wall_max``, ...); MB per simulated second (``rrd_mb_per_s``, ``mcap_mb_per_s``,
    ``mb_per_s``) of the "both" runs, and ``metrics_equal`` (1.0 when every run's metrics,
    wall-clock keys aside, equal the first unrecorded run's)."""
    configs = tuple(c for c in CONFIGS if c in configs or c == "off")
    runs: dict[str, list[dict[str, Any]]] = {k: [] for k in configs}
    for i in range(repeats):
        for label in configs[:: 1 if i % 2 == 0 else -1]:
            runs[label].append(run_in_child(Path(scenario_path), duration, label, full_rate))
    reference = runs["off"][0]["metrics"]
    sim_s = float(reference.get("duration_s", duration))
    out: dict[str, float] = {"sim_s": sim_s}
    off = {m: np.array([r[m] for r in runs["off"]]) for m in MEASURES}
    for label, rows in runs.items():
        for m in MEASURES:
            a = np.array([r[m] for r in rows])
            out[f"{label}_{m}_s"] = float(a.min())
            if label != "off":
                ratio = a / off[m] - 1.0
                out[f"{label}_{m}"] = float(np.median(ratio))
                out[f"{label}_{m}_min"], out[f"{label}_{m}_max"] = float(ratio.min()), float(
                    ratio.max())
    sized = runs["both"] if "both" in runs else []
    rrd = float(np.median([r["rrd_mb"] for r in sized])) if sized else 0.0
    mcap = float(np.median([r["mcap_mb"] for r in sized])) if sized else 0.0
    out["rrd_mb_per_s"], out["mcap_mb_per_s"] = rrd / sim_s, mcap / sim_s
    out["mb_per_s"] = (rrd + mcap) / sim_s
    out["metrics_equal"] = float(all(r["metrics"] == reference
                                     for rows in runs.values() for r in rows))
    return out


def in_run_share(scenario_path: Path, duration: float, repeats: int) -> dict[str, float]:
    """What the recorders' own code takes of the main thread inside recorded runs (each in a
    fresh process, timed call by call: steady on a loaded machine, as both sides of the
    ratio slow down alike) over ``max(2, repeats // 2)`` runs: ``share`` (median),
    ``share_min``, ``share_max`` (of the tick loop's main-thread CPU), ``ms_per_s`` (main-
    thread CPU per sim s) and ``extra_ms_per_s`` (building grid messages and DS fields)."""
    runs = [run_in_child(scenario_path, duration, "split")
            for _ in range(max(2, repeats // 2))]
    share = np.array([r["recorders"] / r["loop"] for r in runs])
    ms = np.array([r["recorders"] for r in runs]) * 1e3 / duration
    extra = np.array([r["grid_messages"] + r["ds_field"] for r in runs]) * 1e3 / duration
    return {"share": float(np.median(share)), "share_min": float(share.min()),
            "share_max": float(share.max()), "ms_per_s": float(np.median(ms)),
            "extra_ms_per_s": float(np.median(extra))}


def describe_share(s: dict[str, float]) -> str:
    return (f"in recorded runs, the recorders' own calls: {s['ms_per_s']:.2f} ms main-thread "
            f"CPU per sim s = {s['share']:.1%} ({s['share_min']:.1%}..{s['share_max']:.1%}) "
            f"of the tick loop's, + {s['extra_ms_per_s']:.2f} ms per sim s building grid "
            "messages and DS fields for them")


def _spread(r: dict[str, float], key: str) -> str:
    """``+4.1% (+2.0..+6.3)``: median (least..most) over rounds."""
    return f"{r[key]:+.1%} ({r[key + '_min']:+.1%}..{r[key + '_max']:+.1%})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=None,
                    help="sim seconds per run (default: straightaway 36, indoor loop and "
                         "ring 120)")
    ap.add_argument("--repeats", type=int, default=5,
                    help="interleaved rounds (ratios: median and spread over rounds)")
    ap.add_argument("--tracks", nargs="*", default=list(TRACKS), choices=list(TRACKS))
    ap.add_argument("--configs", nargs="*", default=["rerun", "mcap", "both", "inline"],
                    choices=list(CONFIGS)[1:],
                    help="configurations to time against recorders off (off-again: the "
                         "unrecorded run once more, this machine's noise)")
    ap.add_argument("--streams", nargs="*", default=["indoor_loop"], choices=list(TRACKS),
                    help="tracks whose per-stream costs are printed")
    ap.add_argument("--full-rate", action="store_true", help="record every sample")
    ap.add_argument("--child", help=argparse.SUPPRESS)  # one run, as JSON (run_in_child)
    args = ap.parse_args()
    if args.child:
        job = json.loads(args.child)
        path = Path(job["scenario"])
        if job["config"] == "split":
            recording_cpu_split(path, 1.0)  # warm-up
            print(json.dumps(recording_cpu_split(path, job["duration"])))
        else:
            print(json.dumps(one_run(path, job["duration"], job["config"], job["full_rate"])))
        return
    print(f"load average {os.getloadavg()[0]:.1f} (2 cores, shared); "
          f"{'full rate' if args.full_rate else 'default rates'}")
    duration = {k: args.duration or v for k, v in DEFAULT_DURATION.items()}
    with tempfile.TemporaryDirectory() as tmp:
        paths = {name: TRACKS[name](Path(tmp)) for name in set(args.tracks) | set(args.streams)}
        if args.tracks:
            print(f"\n{args.repeats} interleaved rounds, one fresh process per run; budget: "
                  f"<= {BUDGET_WALL:.0%} more wall time, <= {BUDGET_MB_PER_S} MB per sim s")
            print("more time than recorders off in the same round, median (least..most) over "
                  "rounds; the tick loop and opening the recorders; 'best vs best': the\n"
                  "least time of a configuration's runs against the least of the unrecorded "
                  "ones (other processes only ever add time, so the least is the steadiest)")
        for name in args.tracks:
            r = recording_cost(paths[name], duration[name], repeats=args.repeats,
                               full_rate=args.full_rate, configs=tuple(args.configs))
            print(f"\n{name}: {r['sim_s']:.0f} s of sim; recorders off: {r['off_wall_s']:.2f} s "
                  f"wall, {r['off_main_s']:.2f} s main-thread CPU (best run); "
                  f"{r['rrd_mb_per_s']:.3f} + {r['mcap_mb_per_s']:.3f} = "
                  f"{r['mb_per_s']:.3f} MB per sim s; metrics "
                  f"{'same' if r['metrics_equal'] else 'DIFFER'}")
            print(f"  {'':<10}{'wall':>26}{'CPU, all threads':>26}{'CPU, main thread':>26}"
                  f"{'best vs best: wall, main':>28}")
            for k in args.configs:
                best = "".join(f"{r[f'{k}_{m}_s'] / r[f'off_{m}_s'] - 1.0:+9.1%}"
                               for m in ("wall", "main"))
                print(f"  {k:<10}" + "".join(f"{_spread(r, f'{k}_{m}'):>26}" for m in MEASURES)
                      + f"{best:>28}")
            print("  " + describe_share(in_run_share(paths[name], duration[name], args.repeats)))
        for name in args.streams:
            print_stream_costs(name, duration[name], args.repeats, args.full_rate, paths[name])


if __name__ == "__main__":
    main()
