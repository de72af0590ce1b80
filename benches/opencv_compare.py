#!/usr/bin/env python3
"""Time agv's Harris against OpenCV's cornerHarris + 3x3 non-maximum suppression on one image,
single-threaded, in one run (the same machine state for both).

    python3 benches/opencv_compare.py [IMAGE] [--repeat N] [--agv PATH]

IMAGE defaults to benches/data/left.png; the agv binary to $CARGO_TARGET_DIR/debug/agv (else
/var/tmp/agv-target/debug/agv, where scripts/env.sh builds, else target/debug/agv). Needs opencv-python-headless and numpy (scripts/setup.sh --bench installs
them into /var/tmp/agv-venv). Prints both medians and the ratio agv / OpenCV.
"""
import argparse
import os
import re
import statistics
import subprocess
import sys
import time

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def opencv_harris(img, block=5, ksize=3, k=0.04):
    """cornerHarris (det - k tr^2 over a block x block box of gradient products), then a 3x3
    non-maximum suppression and a threshold at 1% of the maximum, as agv does."""
    r = cv2.cornerHarris(img, block, ksize, k)
    dil = cv2.dilate(r, np.ones((3, 3), np.uint8))
    keep = (r == dil) & (r > 0.01 * r.max())
    return np.count_nonzero(keep)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("image", nargs="?", default=os.path.join(ROOT, "benches/data/left.png"))
    ap.add_argument("--repeat", type=int, default=200)
    # scripts/env.sh builds into /var/tmp/agv-target unless CARGO_TARGET_DIR says otherwise.
    target = os.environ.get("CARGO_TARGET_DIR") or (
        "/var/tmp/agv-target" if os.path.isdir("/var/tmp/agv-target") else os.path.join(ROOT, "target")
    )
    ap.add_argument("--agv", default=os.path.join(target, "debug/agv"))
    a = ap.parse_args()
    cv2.setNumThreads(1)
    img = cv2.imread(a.image, cv2.IMREAD_GRAYSCALE)
    if img is None:
        sys.exit(f"{a.image}: cannot read the image")
    f = img.astype(np.float32)
    times = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        n = opencv_harris(f)
        times.append((time.perf_counter() - t) * 1e3)
    cv_ms = statistics.median(times)
    out = subprocess.run(
        [a.agv, "corners", a.image, "--repeat", str(a.repeat), "--json", os.devnull],
        capture_output=True, text=True, check=True,
    )
    m = re.search(r"median ([0-9.]+) ms", out.stdout)
    if not m:
        sys.exit(f"no median in agv's output: {out.stdout} {out.stderr}")
    agv_ms = float(m.group(1))
    print(f"image            {a.image} ({img.shape[1]}x{img.shape[0]})")
    print(f"opencv {cv2.__version__:<9} cornerHarris + 3x3 NMS: median {cv_ms:.3f} ms ({n} maxima), 1 thread")
    print(f"agv harris       median {agv_ms:.3f} ms ({out.stderr.strip()})")
    print(f"ratio agv/opencv {agv_ms / cv_ms:.2f}")


if __name__ == "__main__":
    main()
