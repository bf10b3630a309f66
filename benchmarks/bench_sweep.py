"""Sweep scaling: trials per minute with 1 and 2 local workers, and on Ray.

Runs the same trials (a scenario's first ``--trials`` seeds, SBAMP and pure pursuit) with
the local process pool at 1 and 2 workers and with the Ray executor (a local Ray instance,
or the cluster at $RAY_ADDRESS), each into a fresh directory, and prints trials per minute,
the speed-up over one worker, the peak memory of a trial's worker process and, for Ray,
what the driver collected. On a shared machine the 2-worker speed-up can only be as good
as the second core is free: the load average is printed before and after.

    python benchmarks/bench_sweep.py [--scenario ...] [--trials 4] [--duration 40]

The default is the indoor-loop safety campaign cut to 40 s of sim time per trial, so a
trial's own work (not a worker's start-up) dominates, as in real sweeps.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from sbamp_twin.scenario import load_scenario
from sbamp_twin.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]


def timed_sweep(scenario_path: Path, trials: int, workers: int, executor: str,
                duration: float | None) -> tuple[float, int, dict]:
    """(wall seconds, trials run, summary) of one sweep into a fresh directory."""
    sc = load_scenario(scenario_path)
    if duration is not None:
        sc = sc.with_overrides(duration_s=duration)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_sweep(sc, Path(tmp) / "sweep", trials=trials, workers=workers,
                            executor=executor)
        return time.perf_counter() - t0, summary["completed"], summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path,
                    default=ROOT / "scenarios" / "campaign_indoor_loop.yaml")
    ap.add_argument("--trials", type=int, default=4, help="seeds per condition and arm")
    ap.add_argument("--duration", type=float, default=40.0, help="override duration_s")
    ap.add_argument("--no-ray", action="store_true", help="skip the Ray executor")
    args = ap.parse_args()
    print(f"load average before {os.getloadavg()[0]:.1f} (2 cores, shared); "
          f"{args.scenario.name}, {args.trials} seeds per condition and arm")
    rows = []
    for workers, executor in [(1, "local"), (2, "local")] + ([] if args.no_ray
                                                              else [(2, "ray")]):
        wall, n, summary = timed_sweep(args.scenario, args.trials, workers, executor,
                                       args.duration)
        rows.append((workers, executor, wall, n, summary))
    base = rows[0][3] / rows[0][2]
    print(f"{'executor':<10}{'workers':>8}{'trials':>8}{'wall s':>9}{'trials/min':>12}"
          f"{'vs 1 worker':>13}")
    for workers, executor, wall, n, _ in rows:
        rate = n / wall
        print(f"{executor:<10}{workers:>8}{n:>8}{wall:>9.1f}{60 * rate:>12.2f}"
              f"{rate / base:>12.2f}x")
    # ru_maxrss of waited-for children: the largest local worker process (KiB on Linux)
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    print(f"\npeak memory of a local worker process: {child:.0f} MiB")
    for _, executor, _, n, summary in rows:
        if executor == "ray":
            ray = summary["ray"]
            print(f"ray ({ray['address']}, nodes {', '.join(ray['nodes'])}): peak worker "
                  f"{ray['peak_worker_rss_mib']:.0f} MiB, collected {ray['collected_mib']:.2f}"
                  f" MiB for {n} trials ({1024 * ray['collected_mib'] / max(n, 1):.0f} KiB each)")
    print(f"load average after {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
