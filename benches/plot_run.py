#!/usr/bin/env python3
"""Plot a run: the world's layout (factory model grey/blue, unexpected obstacles red, targets
yellow), the true and estimated paths, and the localisation error over time.

    agv run WORLD --trajectory run.csv [--obstacles cells.csv]
    python3 benches/plot_run.py WORLD run.csv out.png [cells.csv]     (needs matplotlib)

With cells.csv, the obstacle layer the stack held at the end is drawn as dark red dots, the
shadow behind its faces (planned round as occupied until its floor is seen) as orange ones.
"""
import csv
import math
import sys
import tomllib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Polygon


def box_corners(cx, cy, l, w, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    pts = [(l / 2, w / 2), (-l / 2, w / 2), (-l / 2, -w / 2), (l / 2, -w / 2)]
    return [(cx + c * x - s * y, cy + s * x + c * y) for x, y in pts]


def main(world_path, csv_path, out, cells_path=None):
    world = tomllib.load(open(world_path, "rb"))
    rows = list(csv.DictReader(open(csv_path)))
    t = [float(r["t"]) for r in rows]
    xt = [float(r["x_true"]) for r in rows]
    yt = [float(r["y_true"]) for r in rows]
    xe = [float(r["x_est"]) for r in rows]
    ye = [float(r["y_est"]) for r in rows]
    err = [1e3 * math.hypot(a - b, c - d) for a, b, c, d in zip(xt, xe, yt, ye)]

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(14, 5.5), gridspec_kw={"width_ratios": [1.6, 1]})
    fac = world.get("factory", {})
    for wl in fac.get("walls", []):
        (x0, y0), (x1, y1) = wl["from"], wl["to"]
        ax.plot([x0, x1], [y0, y1], color="0.4", lw=3)
    for b in fac.get("boxes", []):
        ax.add_patch(Polygon(box_corners(*b["center"], b["size"][0], b["size"][1], math.radians(b.get("yaw_deg", 0))),
                             closed=True, fc="#6e8fc9", ec="k", lw=0.5))
    for b in world.get("unexpected", {}).get("boxes", []):
        ax.add_patch(Polygon(box_corners(*b["center"], b["size"][0], b["size"][1], math.radians(b.get("yaw_deg", 0))),
                             closed=True, fc="#e0503a", ec="k", lw=0.5))
    for m in world.get("unexpected", {}).get("movers", []):
        xs, ys = zip(*m["path"])
        ax.plot(xs, ys, color="#e0803a", ls=":", lw=2)
    for tg in fac.get("targets", []):
        ax.plot(*tg["position"], marker="s", color="gold", mec="k", ms=6)
    wps = world["mission"]["waypoints"]
    ax.plot([p[0] for p in wps], [p[1] for p in wps], "o", color="green", ms=8, mfc="none")
    if cells_path:
        cells = list(csv.DictReader(open(cells_path)))
        seen = [c for c in cells if c.get("kind", "seen") == "seen"]
        shadow = [c for c in cells if c.get("kind") == "shadow"]
        ax.plot([float(c["x"]) for c in seen], [float(c["y"]) for c in seen], "s", color="#7a0000",
                ms=2, label=f"obstacle layer at the end ({len(seen)} cells)")
        if shadow:
            ax.plot([float(c["x"]) for c in shadow], [float(c["y"]) for c in shadow], "s",
                    color="#f09632", ms=1.5,
                    label=f"its shadow: unseen depth behind the faces ({len(shadow)} cells)")
    ax.plot(xt, yt, color="k", lw=1.5, label="truth")
    ax.plot(xe, ye, color="#00a0ff", lw=1, ls="--", label="estimate (EKF)")
    ax.set_aspect("equal")
    ax.set_xlim(world["floor"]["min"][0], world["floor"]["max"][0])
    ax.set_ylim(world["floor"]["min"][1], world["floor"]["max"][1])
    ax.set_title(f"{world['name']}: factory model (blue), unexpected (red), targets (yellow)")
    ax.legend(loc="upper right", fontsize=8)
    ax2.plot(t, err, color="#00a0ff")
    ax2.set_xlabel("sim time (s)")
    ax2.set_yscale("log")
    ax2.set_ylabel("position error (mm, log scale; the start is the operator guess)")
    ax2.set_title("localisation error against truth")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=90)


if __name__ == "__main__":
    if len(sys.argv) not in (4, 5):
        sys.exit(__doc__)
    main(*sys.argv[1:])
