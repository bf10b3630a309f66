#!/usr/bin/env bash
# Regenerates docs/experiments/: every experiment's full sweep through the CLI, its report
# (tables and PNGs), copied next to docs/experiments.md. 440 trials: about 10 minutes on a
# quiet 2-core machine, ~30 minutes on a shared one at load ~10 (2026-12-15).
#   bash docs/reproduce.sh [WORKERS]
# The CLI runs from this checkout (python -m sbamp_twin.cli with the checkout first on
# PYTHONPATH), whichever sbamp_twin is installed.
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
workers=${1:-2}
for name in exp1_lateral_teleport exp1_authors_budget exp2_large_translation exp2_large_rotation exp2_tight_corner \
            exp2_combined obstacle_avoidance_a obstacle_avoidance_b exp3_loop_disturbances; do
  rm -rf "runs/sweeps/$name"
  python -m sbamp_twin.cli sweep "scenarios/$name.yaml" --out "runs/sweeps/$name" --workers "$workers"
  python -m sbamp_twin.cli report "runs/sweeps/$name"
  mkdir -p "docs/experiments/$name"
  rm -f "docs/experiments/$name"/*
  cp "runs/sweeps/$name/report.md" "runs/sweeps/$name"/*.png "docs/experiments/$name/"
done
