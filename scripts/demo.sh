#!/usr/bin/env bash
# Sets everything up (scripts/setup.sh) and runs the pick-and-place tour end to end on the
# simulated PUMA 560, writing its trace to out/tour.csv.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
mkdir -p out
.venv/bin/cosmos run programs/tour.cos --trace out/tour.csv --stats "$@"
echo "trace: out/tour.csv ($(($(wc -l < out/tour.csv) - 1)) ticks)"
