#!/usr/bin/env bash
# The test command (README): sets up everything the tests need on a fresh
# machine, then runs the whole test suite in release mode: the Rust tests
# (`cargo test --workspace --release`), then the Python package (python/)
# built into the test environment and its pytest suite.
# Extra arguments go to `cargo test` alone (e.g. `scripts/test.sh -p gsgtrack-lie`).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup_env.sh
echo "test: GSGTRACK_PYTHON=${GSGTRACK_PYTHON:-<unset>}" >&2
if [ "$#" -gt 0 ]; then
    exec cargo test --release "$@"
fi
# The extension module is tested from Python, not by a Rust harness.
cargo test --release --workspace --exclude gsgtrack-python
if [ -z "${GSGTRACK_PYTHON:-}" ]; then
    echo "test: no Python environment: the Python package's tests are skipped" >&2
    [ "${CI:-}" != "true" ] || exit 1
    exit 0
fi
# pip runs maturin (pinned in scripts/requirements.txt) from the
# environment, on the workspace's target/ (so the crates built above are
# reused), and installs the package as a user would (`pip install ./python`).
pybin="$(dirname "$GSGTRACK_PYTHON")"
PATH="$pybin:$PATH" "$GSGTRACK_PYTHON" -m pip install --quiet --disable-pip-version-check \
    --no-build-isolation --force-reinstall --no-deps ./python
GSGTRACK_BIN="$PWD/target/release/gsgtrack" "$GSGTRACK_PYTHON" -m pytest -q python/tests
