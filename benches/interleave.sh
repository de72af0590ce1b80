#!/bin/bash
# Time two or more agv builds against each other in interleaved rounds (a, b, a, b, ...), so
# that the machine's slow spells hit every build alike, and print each build's median.
#
#   benches/interleave.sh loop    ROUNDS BINARY...   # `agv run` of the default world, every stage on
#   benches/interleave.sh hall    ROUNDS BINARY...   # `agv run worlds/bench_hall.toml --perception off`
#   benches/interleave.sh corners ROUNDS BINARY...   # `agv corners benches/data/left.png --repeat 200`
#   benches/interleave.sh flow    ROUNDS BINARY...   # `agv flow` along 20 frames of the default world
#
# `flow` times the optic flow alone on one thread as the loop runs it (`agv flow --then`: each
# frame smoothed and its pyramid built once; `--max 250 --repeat 5`), on frames 10-29 of `agv
# render worlds/aisle_loop.toml --frames 30` (rendered into $FRAMES, /tmp/agv-flow-frames by
# default, if not there yet). `loop` is the frame's time less the corners' (the loop's stereo
# stage finds them); it also prints each build's flow JSON digest (the same bits or not).
#
# Copy each build's binary somewhere first (cp $CARGO_TARGET_DIR/release/agv /tmp/agv_new), and
# build with --release for the figures the issues ask for. Run from the repository's root.
set -euo pipefail
mode=${1:?loop, hall, corners or flow}; rounds=${2:?rounds}; shift 2
[ $# -ge 1 ] || { echo "name at least one agv binary" >&2; exit 2; }
frames=${FRAMES:-/tmp/agv-flow-frames}
if [ "$mode" = flow ] && [ ! -f "$frames/left_0029.png" ]; then
  "$1" render worlds/aisle_loop.toml --out "$frames" --frames 30 >/dev/null 2>&1 ||
    { echo "agv render worlds/aisle_loop.toml --out $frames failed" >&2; exit 1; }
fi
seq_args=("$frames/left_0010.png" "$frames/left_0011.png" --then)
for i in $(seq 12 29); do seq_args+=("$frames/$(printf 'left_%04d.png' "$i")"); done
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
      flow)
        json=$(mktemp)
        out=$("$b" flow "${seq_args[@]}" --max 250 --repeat 5 --json "$json" 2>&1 | tail -1)
        echo "$out" | sed -E 's/median ([0-9.]+) ms.*edges ([0-9.]+), normal flow ([0-9.]+), corners ([0-9.]+), tracking [0-9]+ corners ([0-9.]+), propagation ([0-9.]+)/\1 \2 \3 \4 \5 \6/' |
          awk -v b="$b" '{printf "%s loop %.3f edges %s normal %s tracking %s propagation %s\n", b, $1 - $4, $2, $3, $5, $6}'
        echo "$b json $(md5sum "$json" | cut -c1-12)" >&2
        rm -f "$json" ;;
      *) echo "unknown mode $mode (loop, hall, corners or flow)" >&2; exit 2 ;;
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
