#!/usr/bin/env bash
# The test command: install what the tests need (scripts/setup.sh), then run every test.
# Extra arguments go to `cargo test` (for example a test name to filter on).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export AGV_RERUN=${AGV_RERUN:-${AGV_VENV:-/var/tmp/agv-venv}/bin/rerun}
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-/var/tmp/agv-target}
cargo test "$@"
