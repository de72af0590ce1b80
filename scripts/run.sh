#!/usr/bin/env bash
# The run command: install what running needs (scripts/setup.sh: Mesa's lavapipe Vulkan driver for
# the cameras, the rerun viewer), then drive the default world in closed loop and write a
# recording. Arguments go to `agv run`; with none it writes default.rrd.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
source scripts/env.sh
if [ $# -eq 0 ]; then set -- --record default.rrd; fi
cargo run --quiet -- run "$@"
