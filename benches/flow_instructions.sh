#!/bin/bash
# The optic flow's instructions per frame, in all and by part, counted by valgrind's callgrind:
# a figure that does not move with the machine's speed (its wall times swing by 40 % from one
# minute to the next here), for telling whether a change did less work. It is not a time: a
# cache miss or a wider vector counts as one instruction. Wall times: `benches/interleave.sh
# flow`.
#
#   benches/flow_instructions.sh BINARY...
#
# Each build runs `agv flow --then` along frames 10-19 of `agv render worlds/aisle_loop.toml
# --frames 30` (as the loop runs it: each frame smoothed and its pyramid built once; 9 pairs),
# rendered into $FRAMES (/tmp/agv-flow-frames by default) if not there yet. Per frame: `loop`
# is the flow less its corner detector (the loop's stereo stage finds the corners), then the
# parts that the compiler kept as functions (an inlined one has no line). The digest of the flow
# JSON says whether two builds give the same bits. Run from the repository's root; valgrind is
# installed with apt-get where it is missing (as root).
set -euo pipefail
[ $# -ge 1 ] || { echo "name at least one agv binary" >&2; exit 2; }
if ! command -v valgrind >/dev/null; then
  [ "$(id -u)" = 0 ] || { echo "valgrind is missing: apt-get install valgrind (as root)" >&2; exit 2; }
  apt-get install -y -q valgrind >/dev/null
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
frames=${FRAMES:-/tmp/agv-flow-frames}
if [ ! -f "$frames/left_0029.png" ]; then
  "$1" render worlds/aisle_loop.toml --out "$frames" --frames 30 >"$work/render.log" 2>&1 ||
    { cat "$work/render.log" >&2; exit 1; }
fi
args=("$frames/left_0010.png" "$frames/left_0011.png" --then)
for i in $(seq 12 19); do args+=("$frames/$(printf 'left_%04d.png' "$i")"); done
pairs=9
for b in "$@"; do
  valgrind --tool=callgrind --callgrind-out-file="$work/cg" "$b" flow "${args[@]}" --max 250 \
    --json "$work/flow.json" >/dev/null 2>&1
  callgrind_annotate --inclusive=yes "$work/cg" 2>/dev/null | python3 -c '
import re, sys
pairs, name, digest = int(sys.argv[1]), sys.argv[2], sys.argv[3]
parts = [
    ("flow", "EdgeFlow::compute_with"),
    ("corners", "as agv::perception::corners::CornerDetector>::detect"),
    ("edges", "Canny::contours_of_smoothed"),
    ("tracking", "PyramidLk::track"),
    ("pyramid", "lk::build_pyramid"),
    ("nearest corners", "CornerGrid::flow_at"),
    ("normal flow", "NormalFlow::compute_coarse_to_fine"),
    ("smoothing", "image::gaussian_gradient"),
    ("stretches", "stretches::stretches"),
    ("propagation", "Propagation>::propagate"),
]
best = {}
for line in sys.stdin:
    m = re.match(r"\s*([\d,]+)\s", line)
    if not m:
        continue
    n = int(m.group(1).replace(",", ""))
    for k, sym in parts:
        if re.search(re.escape(sym) + r"(\s|$| \[)", line):
            best[k] = max(best.get(k, 0), n)
per = {k: v / pairs / 1e6 for k, v in best.items()}
loop = per.get("flow", 0) - per.get("corners", 0)
rest = "  ".join(f"{k} {per[k]:.2f}" for k, _ in parts[2:] if k in per)
flow, corners = per.get("flow", 0), per.get("corners", 0)
print(f"{name}  loop {loop:.2f} M instructions a frame (flow {flow:.2f} less corners {corners:.2f});  {rest};  json {digest}")
' "$pairs" "$b" "$(md5sum "$work/flow.json" | cut -c1-12)"
done
