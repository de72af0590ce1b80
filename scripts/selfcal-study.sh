#!/usr/bin/env bash
# What the rectification's self-calibration restores of the calibration study (issue 18 part 3,
# docs/CALIBRATION.md "Part 3"): run deploy/sweeps/selfcal.toml (started again, it goes on where
# it stopped), then write its table between the <!-- selfcal:begin --> and <!-- selfcal:end -->
# lines of docs/CALIBRATION.md.
#
#   scripts/selfcal-study.sh [OUT]
#
# OUT: the sweep's folder (default /var/tmp/agv-calibration/selfcal). JOBS: parallel runs
# (default: the cores). 300 runs, about 35 minutes on two cores.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
source scripts/env.sh
SPEC=deploy/sweeps/selfcal.toml
OUT=${1:-/var/tmp/agv-calibration/selfcal}
JOBS=${JOBS:-$(nproc)}
cargo build --quiet
AGV="$CARGO_TARGET_DIR/debug/agv"
# Exit 1 is "some runs failed", which a study of errors expects; 2 and more are errors.
status=0
"$AGV" sweep "$SPEC" --out "$OUT" --jobs "$JOBS" --record none --robot robot/agv.toml || status=$?
if [ "$status" -gt 1 ]; then exit "$status"; fi
python3 scripts/selfcal_table.py "$OUT" "$SPEC" "$(date -u +%Y-%m-%d)" \
  "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
echo "selfcal    $OUT: table in docs/CALIBRATION.md"
