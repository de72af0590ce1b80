#!/usr/bin/env python3
"""Time agv's corner detectors (Harris, Wang–Brady, SUSAN) against OpenCV's cornerHarris + 3x3
non-maximum suppression, goodFeaturesToTrack (Shi–Tomasi) and FAST on one image, single-threaded,
in one run (the same machine state for all), the rounds interleaved and the best median kept;
also the ratio of each agv detector to cornerHarris timed just before and after it in each round
(the median and range over the rounds), which the machine's slow spells do not skew.

    python3 benches/opencv_compare.py [IMAGE] [--repeat N] [--rounds R] [--agv PATH]

IMAGE defaults to benches/data/left.png; the agv binary to $CARGO_TARGET_DIR/debug/agv (else
/var/tmp/agv-target/debug/agv, where scripts/env.sh builds, else target/debug/agv). Needs opencv-python-headless and numpy (scripts/setup.sh --bench installs
them into /var/tmp/agv-venv). Prints every median and the ratios of each agv detector to our
Harris and to OpenCV's cornerHarris.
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


def shi_tomasi(img):
    pts = cv2.goodFeaturesToTrack(img, 500, 0.01, 3)
    return 0 if pts is None else len(pts)


def fast(img):
    return len(cv2.FastFeatureDetector_create(threshold=20, nonmaxSuppression=True).detect(img))


def time_cv(fn, img, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        n = fn(img)
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times), n


def time_agv(exe, image, detector, repeat):
    out = subprocess.run(
        [exe, "corners", image, "--detector", detector, "--repeat", str(repeat),
         "--json", os.devnull],
        capture_output=True, text=True, check=True,
    )
    m = re.search(r"median ([0-9.]+) ms", out.stdout)
    if not m:
        sys.exit(f"no median in agv's output: {out.stdout} {out.stderr}")
    return float(m.group(1)), out.stderr.strip()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("image", nargs="?", default=os.path.join(ROOT, "benches/data/left.png"))
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=30)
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
    cv = {"cornerHarris + 3x3 NMS": (opencv_harris, f), "goodFeaturesToTrack": (shi_tomasi, img),
          "FAST-9": (fast, img)}
    ours = ["harris", "wang-brady", "susan"]
    best = {}
    info = {}
    # Each round's agv time over the cornerHarris times just before and after it: this
    # machine's speed drifts by up to 1.6x over minutes, and a ratio within a round cancels it.
    ratios = {d: [] for d in ours}
    # Interleaved rounds: a slow spell of the machine hits every detector alike.
    for _ in range(a.rounds):
        for name, (fn, im) in cv.items():
            ms, n = time_cv(fn, im, a.repeat)
            best[name] = min(best.get(name, ms), ms)
            info[name] = f"{n} corners"
        before = time_cv(opencv_harris, f, a.repeat)[0]
        for d in ours:
            ms, note = time_agv(a.agv, a.image, d, a.repeat)
            best[d] = min(best.get(d, ms), ms)
            info[d] = note
            after = time_cv(opencv_harris, f, a.repeat)[0]
            ratios[d].append(ms / ((before + after) / 2))
            before = after
    print(f"image  {a.image} ({img.shape[1]}x{img.shape[0]}), opencv {cv2.__version__}, 1 thread, "
          f"best of {a.rounds} medians of {a.repeat}")
    for name in list(cv) + ours:
        extra = ""
        if name in ours:
            extra = (f"  {best[name] / best['harris']:.2f}x agv harris, "
                     f"{best[name] / best['cornerHarris + 3x3 NMS']:.2f}x cornerHarris")
        print(f"{name:<24} {best[name]:7.3f} ms  ({info[name]}){extra}")
    for d in ours:
        r = sorted(ratios[d])
        print(f"{d:<24} / cornerHarris within each round: median {statistics.median(r):.2f}, "
              f"range {r[0]:.2f}-{r[-1]:.2f} over {len(r)} rounds")


if __name__ == "__main__":
    main()
