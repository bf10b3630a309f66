"""Benchmark: what driving the twin through an environment costs against ``run``.

Run: ``python benchmarks/bench_envs.py [--duration 20] [--repeat 3]``.

The same controller (a scan-only gap follower) drives the same scenario (the indoor loop,
default lidar noise) three ways: ``sbamp-twin run``'s loop with the policy arm (the
baseline), ``SbampTwin-v0`` (gymnasium, one step per 60 Hz control tick) and
``make_dm_env`` (dm_control). Printed per way: the best of ``--repeat`` wall times for
``--duration`` s of sim, the real-time factor and the ratio to the baseline measured in
the same run. Building a run (``reset``) is timed separately.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sbamp_twin.envs import default_scenario, make_dm_env
from sbamp_twin.envs.gym_env import SbampTwinEnv
from sbamp_twin.runtime.sim_runner import SimRun


def gap_follower(obs: dict) -> tuple[float, float]:
    scan = obs["scan"]
    angles = np.linspace(-0.75 * np.pi, 0.75 * np.pi, len(scan))
    depth = np.convolve(np.where(np.abs(angles) < 0.5 * np.pi, scan, 0.0), np.ones(41) / 41,
                        mode="same")
    return float(np.clip(0.8 * angles[int(np.argmax(depth))], -0.4, 0.4)), 1.0


def via_run(duration: float) -> tuple[float, float]:
    t0 = time.perf_counter()
    sim = SimRun(default_scenario().with_overrides(duration_s=duration, arm="policy",
                                                   policy=None))
    sim.stack.policy = gap_follower
    t1 = time.perf_counter()
    sim.run()
    return time.perf_counter() - t1, t1 - t0


def via_gym(duration: float) -> tuple[float, float]:
    env = SbampTwinEnv(duration_s=duration)
    t0 = time.perf_counter()
    obs, _ = env.reset(seed=0)
    t1 = time.perf_counter()
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(gap_follower(obs))
        done = terminated or truncated
    return time.perf_counter() - t1, t1 - t0


def via_dm(duration: float) -> tuple[float, float]:
    env = make_dm_env(duration_s=duration)
    t0 = time.perf_counter()
    ts = env.reset()
    t1 = time.perf_counter()
    while not ts.last():
        ts = env.step(np.asarray(gap_follower(ts.observation)))
    return time.perf_counter() - t1, t1 - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="sim seconds per episode")
    ap.add_argument("--repeat", type=int, default=3, help="episodes per way (best is shown)")
    args = ap.parse_args()
    ways = {"run (policy arm), baseline": via_run, "SbampTwin-v0 (gymnasium)": via_gym,
            "make_dm_env (dm_control)": via_dm}
    best: dict[str, tuple[float, float]] = {}
    for name, fn in ways.items():
        fn(1.0)  # warm up compiled kernels
        times = [fn(args.duration) for _ in range(args.repeat)]
        best[name] = (min(t[0] for t in times), min(t[1] for t in times))
    base = best["run (policy arm), baseline"][0]
    print(f"{args.duration:g} s of sim on the indoor loop, best of {args.repeat}")
    print(f"{'way':30s} {'wall s':>8s} {'x real':>8s} {'vs run':>8s} {'reset s':>8s}")
    for name, (wall, build) in best.items():
        print(f"{name:30s} {wall:8.3f} {args.duration / wall:8.1f} {wall / base:8.2f} "
              f"{build:8.3f}")


if __name__ == "__main__":
    main()
