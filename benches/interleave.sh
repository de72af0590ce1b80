#!/bin/bash
# Time two or more agv builds against each other in interleaved rounds (a, b, a, b, ...), so
# that the machine's slow spells hit every build alike, and print each build's median.
#
#   benches/interleave.sh loop    ROUNDS BINARY...   # `agv run` of the default world, every stage on
#   benches/interleave.sh hall    ROUNDS BINARY...   # `agv run worlds/bench_hall.toml --perception off`
#   benches/interleave.sh corners ROUNDS BINARY...   # `agv corners benches/data/left.png --repeat 200`
#
# Copy each build's binary somewhere first (cp $CARGO_TARGET_DIR/release/agv /tmp/agv_new), and
# build with --release for the figures the issues ask for. Run from the repository's root.
set -euo pipefail
mode=${1:?loop, hall or corners}; rounds=${2:?rounds}; shift 2
[ $# -ge 1 ] || { echo "name at least one agv binary" >&2; exit 2; }
for _ in $(seq "$rounds"); do
  for b in "$@"; do
    case $mode in
      loop | hall)
        args=(run); [ "$mode" = hall ] && args=(run worlds/bench_hall.toml --perception off)
        out=$(/usr/bin/time -f "TIME %e %U %S" "$b" "${args[@]}" 2>&1)
        f=$(grep -o 'real-time factor [0-9.]*' <<<"$out" | awk '{print $3}')
        cpu=$(grep '^TIME' <<<"$out" | awk '{print $3 + $4}')
        flow=$(grep -oE 'flow [0-9.]+ ms a frame' <<<"$out" | awk '{print $2}' || true)
        echo "$b factor $f cpu $cpu flow ${flow:--}" ;;
      corners)
        m=$("$b" corners benches/data/left.png --detector "${DETECTOR:-harris}" --repeat 200 \
          --json /dev/null 2>/dev/null | grep -o 'median [0-9.]*' | awk '{print $2}')
        echo "$b ms $m" ;;
      *) echo "unknown mode $mode (loop, hall or corners)" >&2; exit 2 ;;
    esac
  done
done | tee /dev/stderr | python3 -c '
import statistics, sys
runs = {}
for line in sys.stdin:
    f = line.split()
    runs.setdefault(f[0], []).append(f[1:])
for b, rs in runs.items():
    cols = {}
    for r in rs:
        for k, v in zip(r[::2], r[1::2]):
            if v != "-":
                cols.setdefault(k, []).append(float(v))
    print(b, "  ".join(f"{k} median {statistics.median(v):.3g} (min {min(v):.3g}, max {max(v):.3g})" for k, v in cols.items()))
'
