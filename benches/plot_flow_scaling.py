#!/usr/bin/env python3
"""Plot the propagation cost against the distance between corners (seed §6: Hildreth's scheme
quadratic, wave–diffusion linear), from the rows `examples/flow_scaling.rs` writes:

    cargo run --release --example flow_scaling -- --csv scaling.csv --max-hildreth 2000
    python3 benches/plot_flow_scaling.py scaling.csv docs/flow_scaling.png   (needs matplotlib)

Left: iterations to converge (Hildreth's sweeps, the waves' steps); right: wall time. Log-log,
with the least-squares exponent of each series in the legend.
"""
import csv
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def slope(xs, ys):
    lx = [math.log(x) for x in xs]
    ly = [math.log(y) for y in ys]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)


def main(src, out):
    rows = list(csv.DictReader(open(src)))
    if not rows:
        sys.exit(f"{src}: no rows")
    n = [int(r["edgels"]) for r in rows]
    hr = [(int(r["edgels"]), int(r["hildreth_sweeps"]), float(r["hildreth_ms"]))
          for r in rows if r["hildreth_sweeps"]]
    wave_steps = [int(r["wave_steps"]) for r in rows]
    wave_ms = [float(r["wave_ms"]) for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    hn = [h[0] for h in hr]
    for ax, hy, wy, what in ((a, [h[1] for h in hr], wave_steps, "iterations to converge"),
                             (b, [h[2] for h in hr], wave_ms, "wall time, ms (one core)")):
        ax.loglog(hn, hy, "o-", color="tab:red",
                  label=f"Hildreth (Gauss–Seidel sweeps), exponent {slope(hn, hy):.2f}")
        ax.loglog(n, wy, "s-", color="tab:blue",
                  label=f"wave–diffusion (steps), exponent {slope(n, wy):.2f}")
        ax.set_xlabel("edgels between the corners")
        ax.set_ylabel(what)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    a.set_title("Iterations: quadratic against linear")
    b.set_title("Time: n² sweeps of n edgels against n steps of a pulse")
    fig.suptitle("Propagating the corners' flow along a straight contour (agv, examples/flow_scaling.rs)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
