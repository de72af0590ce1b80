"""The self-calibration study's table (scripts/selfcal-study.sh): for each world, right-camera
rotation and pipeline, the runs with the self-calibration off and on side by side, written into
docs/CALIBRATION.md between <!-- selfcal:begin --> and <!-- selfcal:end -->.

    python3 scripts/selfcal_table.py OUT SPEC DAY CPU
"""
import json
import math
import pathlib
import re
import statistics
import sys

out, spec, day, cpu = sys.argv[1:5]
PITCH = "camera_model.right_rotation_error_deg[1]"
YAW = "camera_model.right_rotation_error_deg[2]"
SOURCES = "perception.obstacle_sources"
ON = "rectification.self_calibrate"

rows = []
for f in sorted(pathlib.Path(out).glob("results-*.jsonl")):
    for line in f.read_text().splitlines():
        if line.strip():
            rows.append(json.loads(line))
if not rows:
    sys.exit(f"{out}: no results-*.jsonl with runs in it; run scripts/selfcal-study.sh first")


def level(o):
    p, y = o.get(PITCH, 0.0), o.get(YAW, 0.0)
    if p == 0 and y == 0:
        return "none"
    return f"pitch {p:g}°" if p else f"yaw {y:g}°"


def wilson(k, n, z=1.96):
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def med(v):
    v = [x for x in v if x is not None]
    return statistics.median(v) if v else None


def fmt(x, spec=".3f"):
    return "–" if x is None else format(x, spec)


cells = {}
for r in rows:
    o = r["overrides"]
    key = (r["world"], level(o), o.get(SOURCES, "both"), bool(o.get(ON, False)))
    cells.setdefault(key, []).append(r)

order = ["none", "yaw 0.5°", "yaw 1°", "pitch 0.25°", "pitch 1°"]
worlds = sorted({k[0] for k in cells})
lines = [
    f"_Generated {day} from `{spec}` by `scripts/selfcal-study.sh` ({cpu}, dev build, lavapipe);"
    f" {len(rows)} runs._\n",
    "Each cell: runs passed of the seeds (Wilson's 95 % interval), collisions over them, and the"
    " median over the runs of each run's median placement error along the ray. The last column is"
    " the self-calibration's largest angle error against the true rig, 20 s into the run or at its"
    " end if shorter (median over the runs, and the worst), degrees.\n",
]
for w in worlds:
    lines.append(f"\n**{w}**\n")
    lines.append(
        "| rotation | pipeline | off: passed | off: collisions | off: placement p50 (m) |"
        " on: passed | on: collisions | on: placement p50 (m) | on: angle error (°) median / worst |"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for lv in order:
        for src in ["stereo", "observables", "both"]:
            cols = []
            res = None
            for on in (False, True):
                rs = cells.get((w, lv, src, on), [])
                n = len(rs)
                k = sum(r["verdict"] == "PASS" for r in rs)
                lo, hi = wilson(k, n)
                figs = [r.get("figures") or {} for r in rs]
                col = sum(f.get("collisions", 0) for f in figs)
                p50 = med([f.get("placement_p50_m") for f in figs])
                cols += [f"{k}/{n} ({lo:.2f}–{hi:.2f})" if n else "–", str(col) if n else "–", fmt(p50)]
                if on:
                    errs = [f.get("selfcal_residual_deg") for f in figs]
                    errs = [e for e in errs if e is not None]
                    res = f"{fmt(med(errs))} / {fmt(max(errs) if errs else None)}"
            if all(c == "–" for c in cols):
                continue
            lines.append(f"| {lv} | {src} | " + " | ".join(cols) + f" | {res} |")
body = "\n".join(lines) + "\n"
doc = pathlib.Path("docs/CALIBRATION.md")
text = doc.read_text()
block = f"<!-- selfcal:begin -->\n{body}<!-- selfcal:end -->"
new, n = re.subn(r"<!-- selfcal:begin -->.*?<!-- selfcal:end -->", lambda m: block, text, flags=re.S)
if n != 1:
    sys.exit("docs/CALIBRATION.md: needs one <!-- selfcal:begin --> ... <!-- selfcal:end --> block")
doc.write_text(new)
print(body)
