#!/usr/bin/env bash
# Runtime and recording benchmarks of the real processes (BENCHMARKS.md, issues 3 and 4).
# Builds the release binaries and examples, then runs bench/runtime.py, which launches
# the runs, reads their reports, samples CPU from /proc and prints the tables.
#
#   bench/runtime.sh [--only loop,scaling,latency,recording] [--loop-seconds 60] ...
#
# All flags go to bench/runtime.py (see `python3 bench/runtime.py --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --workspace --bins
cargo build --release -p coop-bench --examples
exec python3 bench/runtime.py "$@"
