#!/usr/bin/env bash
# Solver benchmark (not a test): GTSAM through Python vs `gsgtrack solve-g2o`
# on every g2o set in crates/graph/tests/fixtures (or --dir DIR), in one run.
# Sets up the Python venv like the tests, builds the release binary, then
# prints a Markdown table. Arguments go to scripts/bench_solver.py
# (--repeat N, --dir DIR, --only tinyGrid3D,sphere2500).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup_env.sh
[ -n "${GSGTRACK_PYTHON:-}" ] || { echo "bench: no Python with gtsam" >&2; exit 1; }
cargo build --release -q -p gsgtrack-cli
exec "$GSGTRACK_PYTHON" scripts/bench_solver.py --gsgtrack target/release/gsgtrack "$@"
