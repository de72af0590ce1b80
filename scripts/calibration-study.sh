#!/usr/bin/env bash
# The calibration-robustness study (issue 18, docs/CALIBRATION.md), regenerated: run the sweep
# (started again, it goes on where it stopped), then write its tables into docs/CALIBRATION.md
# (between the <!-- study:begin --> and <!-- study:end --> lines) and its plots into
# docs/calibration/.
#
#   scripts/calibration-study.sh [SPEC] [OUT]
#
# SPEC: deploy/sweeps/calibration.toml (the whole study, 1680 runs: hours on two cores; shard it
# on a cluster with deploy/ and give this script the merged folder) or
# deploy/sweeps/calibration_pilot.toml (280 runs, about 45 minutes). OUT: the sweep's folder
# (default /var/tmp/agv-calibration/<spec name>). JOBS: parallel runs (default: the cores).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
source scripts/env.sh
SPEC=${1:-deploy/sweeps/calibration.toml}
OUT=${2:-/var/tmp/agv-calibration/$(basename "$SPEC" .toml)}
JOBS=${JOBS:-$(nproc)}
# The whole study's runs are kept with the project (docs/calibration/runs/, one JSON line a run):
# a fresh machine starts from them, and the sweep skips every id already there. They are valid
# only for a build whose default behaviour is the one they were run with (docs/CALIBRATION.md
# says which).
RUNS=docs/calibration/runs
if [ "$SPEC" = deploy/sweeps/calibration.toml ] && [ ! -s "$OUT/results-0.jsonl" ] \
  && [ -s "$RUNS/results-0.jsonl" ]; then
  mkdir -p "$OUT"
  cp "$RUNS/results-0.jsonl" "$OUT/results-0.jsonl"
fi
cargo build --quiet
AGV="$CARGO_TARGET_DIR/debug/agv"
# Exit 1 is "some runs failed", which a study of errors expects; 2 and more are errors.
status=0
"$AGV" sweep "$SPEC" --out "$OUT" --jobs "$JOBS" --record none || status=$?
if [ "$status" -gt 1 ]; then exit "$status"; fi
if [ "$SPEC" = deploy/sweeps/calibration.toml ]; then
  mkdir -p "$RUNS"
  cat "$OUT"/results-*.jsonl > "$RUNS/results-0.jsonl"
fi
mkdir -p docs/calibration/plots
rm -f docs/calibration/plots/series-*.svg
tables=$(mktemp)
status=0
# By pipeline, split by the reflex: closed_door's world file turns the reflex on, the detours'
# leave it off, so only a split keeps each world's runs in the one-error tables.
"$AGV" sweep-report "$OUT" --series perception.obstacle_sources --split perception.reflex \
  --markdown "$tables" --plots docs/calibration/plots > "$OUT/report.txt" || status=$?
if [ "$status" -gt 1 ]; then exit "$status"; fi
# Only the series plots go into the document's folder; the report's own plots stay in OUT.
find docs/calibration/plots -name '*.svg' ! -name 'series-*' -delete
python3 - "$tables" "$SPEC" "$(date -u +%Y-%m-%d)" "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)" <<'PY'
import sys, re, pathlib
tables, spec, day, cpu = sys.argv[1:5]
doc = pathlib.Path("docs/CALIBRATION.md")
text = doc.read_text()
body = pathlib.Path(tables).read_text()
block = (f"<!-- study:begin -->\n_Generated {day} from `{spec}` by `scripts/calibration-study.sh` "
         f"({cpu}, dev build, lavapipe)._\n\n{body}<!-- study:end -->")
new, n = re.subn(r"<!-- study:begin -->.*?<!-- study:end -->", lambda m: block, text, flags=re.S)
if n != 1:
    sys.exit("docs/CALIBRATION.md: needs one <!-- study:begin --> ... <!-- study:end --> block")
doc.write_text(new)
PY
echo "study      $OUT: tables in docs/CALIBRATION.md, plots in docs/calibration/plots, the full report in $OUT/report.txt"
