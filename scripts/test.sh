#!/usr/bin/env bash
# The test command (README): sets up everything the tests need on a fresh
# machine, then runs the whole test suite in release mode.
# Extra arguments go to `cargo test` (e.g. `scripts/test.sh -p gsgtrack-lie`).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup_env.sh
echo "test: GSGTRACK_PYTHON=${GSGTRACK_PYTHON:-<unset>}" >&2
if [ "$#" -eq 0 ]; then
    set -- --workspace
fi
exec cargo test --release "$@"
