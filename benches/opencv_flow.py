#!/usr/bin/env python3
"""agv's pyramidal Lucas–Kanade (`agv track`) against OpenCV's calcOpticalFlowPyrLK on the same
frames and the same points, single-threaded, in interleaved rounds of one run:

    python3 benches/opencv_flow.py [FRAME0 FRAME1] [--points N] [--repeat N] [--rounds N]

Without frames: the bench image and its copy moved by (2.3, -1.4) px (bilinear, borders
replicated), as in the criterion bench `lk_track_corners_640x480`. The points: N from
goodFeaturesToTrack on FRAME0 (quality 0.001, 3 px apart). Both trackers: 21 x 21 window,
3 levels above the image, at most 30 iterations or a step under 0.01 px; the time is the whole
call, both pyramids included. Each round times agv (the median and the fastest of --repeat
runs inside one process) and then OpenCV (the same of --repeat calls); the ratios are reported
per round and as the median over rounds (the fastest runs are the steadier figure on a shared
machine whose clock drifts). Also the end-point error of both against the known motion (without
frames). Needs opencv-python-headless and numpy (scripts/setup.sh --bench) and a release build
of agv (cargo build --release; $AGV_BIN overrides its path).
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TARGET = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
AGV = os.environ.get("AGV_BIN", os.path.join(TARGET, "release", "agv"))
SHIFT = (2.3, -1.4)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("frames", nargs="*")
    ap.add_argument("--points", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    if len(a.frames) not in (0, 2):
        sys.exit("give two frames, or none for the bench image and its shifted copy")
    if not os.path.exists(AGV):
        sys.exit(f"{AGV}: no agv binary; run cargo build --release (or set AGV_BIN)")
    cv2.setNumThreads(1)
    tmp = tempfile.mkdtemp(prefix="agv_lk_")
    if a.frames:
        f0, f1 = a.frames
        img = cv2.imread(f0, cv2.IMREAD_GRAYSCALE)
        moved = cv2.imread(f1, cv2.IMREAD_GRAYSCALE)
        if img is None or moved is None:
            sys.exit(f"cannot read {f0} or {f1}")
        known = None
    else:
        f0 = os.path.join(ROOT, "benches/data/left.png")
        img = cv2.imread(f0, cv2.IMREAD_GRAYSCALE)
        if img is None:
            sys.exit(f"{f0}: cannot read the image")
        m = np.float32([[1, 0, SHIFT[0]], [0, 1, SHIFT[1]]])
        moved = cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REPLICATE)
        f1 = os.path.join(tmp, "moved.png")
        cv2.imwrite(f1, moved)
        known = SHIFT
    pts = cv2.goodFeaturesToTrack(img, a.points, 0.001, 3).astype(np.float32)
    pfile = os.path.join(tmp, "points.json")
    json.dump({"points": pts[:, 0, :].tolist()}, open(pfile, "w"))
    out = os.path.join(tmp, "tracks.json")
    cmd = [AGV, "track", f0, f1, "--points", pfile, "--window", "21", "--levels", "3",
           "--json", out, "--repeat", str(a.repeat)]
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
    ratios, ours, theirs, fastest = [], [], [], []
    for r in range(a.rounds):
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            sys.exit(f"agv track failed: {run.stderr}")
        ms = float(re.search(r"median ([0-9.]+) ms", run.stdout).group(1))
        ms_min = float(re.search(r"fastest ([0-9.]+) ms", run.stdout).group(1))
        times = []
        for _ in range(a.repeat):
            t = time.perf_counter()
            p1, st, _ = cv2.calcOpticalFlowPyrLK(img, moved, pts, None, winSize=(21, 21),
                                                 maxLevel=3, criteria=criteria)
            times.append((time.perf_counter() - t) * 1e3)
        cv = statistics.median(times)
        ours.append(ms)
        theirs.append(cv)
        ratios.append(ms / cv)
        fastest.append(ms_min / min(times))
        print(f"round {r + 1}: agv {ms:.2f} ms (fastest {ms_min:.2f}), opencv {cv:.2f} ms "
              f"(fastest {min(times):.2f}), ratio {ms / cv:.2f} (fastest {ms_min / min(times):.2f})")
    tracks = json.load(open(out))["tracks"]
    line = (f"{len(pts)} points; agv median {statistics.median(ours):.2f} ms "
            f"({sum(t is not None for t in tracks)} tracked), opencv {cv2.__version__} median "
            f"{statistics.median(theirs):.2f} ms ({int(st.sum())} tracked); "
            f"ratio median {statistics.median(ratios):.2f} (rounds {min(ratios):.2f}-{max(ratios):.2f}), "
            f"of the fastest runs {statistics.median(fastest):.2f}")
    if known:
        e_cv = np.hypot(p1[:, 0, 0] - pts[:, 0, 0] - known[0],
                        p1[:, 0, 1] - pts[:, 0, 1] - known[1])[st[:, 0] == 1]
        e_agv = [np.hypot(t[2] - known[0], t[3] - known[1]) for t in tracks if t is not None]
        line += (f"; end-point error median agv {np.median(e_agv):.4f} px, "
                 f"opencv {np.median(e_cv):.4f} px")
    print(line)


if __name__ == "__main__":
    main()
