#!/usr/bin/env python3
"""Plot DROID's depth uncertainty against the frames a point has been seen in (seed §4: it
shrinks as the robot moves past), with the points' true 3-D error, from the CSV the test writes:

    AGV_DROID_CSV=docs/droid_depth.csv cargo test --test vision droid_depth -- --nocapture
    python3 benches/plot_droid_depth.py docs/droid_depth.csv docs/droid_depth.png   (needs matplotlib)

The points are those started from their viewing ray (no stereo) and seen 30 times on the
droid_pallet drive; each curve is the median over them at each sighting (log scale).
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def main(src, out):
    rows = list(csv.DictReader(open(src)))
    if not rows:
        sys.exit(f"{src}: no rows")
    k = [int(r["sighting"]) for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.semilogy(k, [float(r["median_depth_sigma_m"]) for r in rows], "o-", label="median 1-sigma depth (filter)")
    ax.semilogy(k, [float(r["median_error_m"]) for r in rows], "s--", label="median 3-D error (truth)")
    ax.semilogy(k, [float(r["p90_error_m"]) for r in rows], ":", color="gray", label="90th percentile 3-D error")
    ax.set_xlabel("frames the point has been seen in")
    ax.set_ylabel("metres")
    ax.set_title("DROID: depth uncertainty as the robot drives past (ray start)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: plot_droid_depth.py IN.csv OUT.png")
    main(sys.argv[1], sys.argv[2])
