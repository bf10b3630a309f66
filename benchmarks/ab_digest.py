"""Bit-identity A/B check for optimisations that claim to change no result.

Runs every scenario in ``scenarios/`` x both built-in arms x seeds (default 0 and 1) with
the recorders off, and prints one digest per run: a SHA-256 of its metrics (wall-clock keys
removed, floats exact) and of its full-rate true trajectory. Run it on the tree before and
after a change and compare the files; any differing line names the run that changed.

    python benchmarks/ab_digest.py --out before.json            # on the old tree
    python benchmarks/ab_digest.py --out after.json --compare before.json

Long scenarios are cut at ``--max-duration`` sim seconds (default 40 s, enough to pass the
first disturbances of every experiment); ``--only`` restricts to scenario names containing
a string. A sweep's conditions are not expanded: the scenario as written is run.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from sbamp_twin.metrics import without_wall_clock
from sbamp_twin.runtime.sim_runner import SimRun
from sbamp_twin.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
ARMS = ("sbamp", "rrt_pure_pursuit")


def digest(path: Path, arm: str, seed: int, max_duration: float) -> str:
    sc = load_scenario(path)
    sc = sc.with_overrides(arm=arm, seed=seed, duration_s=min(sc.duration_s, max_duration))
    run = SimRun(sc)
    metrics = run.run()
    h = hashlib.sha256()
    # repr of floats is exact (shortest round-trip), so equal text means equal bits
    h.update(json.dumps(without_wall_clock(metrics), sort_keys=True, default=repr).encode())
    h.update(np.asarray(run.trajectory, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="write the digests here (JSON)")
    ap.add_argument("--compare", type=Path, help="digests of the other tree: report differences")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--max-duration", type=float, default=40.0)
    ap.add_argument("--only", default="", help="only scenarios whose file name contains this")
    args = ap.parse_args()
    files = sorted(p for p in (ROOT / "scenarios").glob("*.yaml") if args.only in p.name)
    result: dict[str, str] = {}
    t0 = time.perf_counter()
    for path in files:
        for arm in ARMS:
            for seed in args.seeds:
                key = f"{path.stem}/{arm}/seed{seed}"
                result[key] = digest(path, arm, seed, args.max_duration)
                print(f"{key:<55} {result[key]}", flush=True)
    args.out.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    print(f"{len(result)} runs in {time.perf_counter() - t0:.0f} s -> {args.out}")
    if args.compare:
        other = json.loads(args.compare.read_text())
        diff = [k for k in result if other.get(k) != result[k]]
        missing = [k for k in other if k not in result]
        for k in diff:
            print(f"DIFFERS: {k}  {other.get(k)} -> {result[k]}")
        print(f"{len(result) - len(diff)} of {len(result)} identical"
              + (f"; {len(missing)} only in {args.compare}" if missing else ""))
        sys.exit(1 if diff else 0)


if __name__ == "__main__":
    main()
