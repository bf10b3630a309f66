#!/usr/bin/env bash
# Regenerates docs/experiments/: every experiment's full sweep through the CLI, its report
# (tables and PNGs), copied next to docs/experiments.md. About 10 minutes on 2 cores.
#   bash docs/reproduce.sh [WORKERS]
set -euo pipefail
cd "$(dirname "$0")/.."
workers=${1:-2}
for name in exp1_lateral_teleport exp1_authors_budget exp2_large_translation exp2_large_rotation exp2_tight_corner \
            exp2_combined obstacle_avoidance_a obstacle_avoidance_b exp3_loop_disturbances; do
  rm -rf "runs/sweeps/$name"
  sbamp-twin sweep "scenarios/$name.yaml" --out "runs/sweeps/$name" --workers "$workers"
  sbamp-twin report "runs/sweeps/$name"
  mkdir -p "docs/experiments/$name"
  rm -f "docs/experiments/$name"/*
  cp "runs/sweeps/$name/report.md" "runs/sweeps/$name"/*.png "docs/experiments/$name/"
done
