#!/usr/bin/env bash
# The test command: install what the tests need (scripts/setup.sh), then run every test.
# Extra arguments go to `cargo test` (for example a test name to filter on).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
source scripts/env.sh
cargo test "$@"
