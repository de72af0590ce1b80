#!/usr/bin/env python3
"""OpenCV's calcOpticalFlowPyrLK on the bench frame, for comparison with agv's Lucas–Kanade
(`cargo bench --profile dev --bench vision -- lk_`, the same frame and motion):

    python3 benches/opencv_flow.py [IMAGE] [--points N] [--repeat N]

The second frame is the image moved by (2.3, -1.4) px (bilinear, borders replicated), as in the
criterion bench; N points from goodFeaturesToTrack; 21 x 21 window, 3 levels, 1 thread; the
median of the whole call (both pyramids included). Needs opencv-python-headless and numpy
(scripts/setup.sh --bench). When `agv flow --repeat` exists this will time both in one run.
"""
import argparse
import os
import statistics
import sys
import time

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("image", nargs="?", default=os.path.join(ROOT, "benches/data/left.png"))
    ap.add_argument("--points", type=int, default=415)
    ap.add_argument("--repeat", type=int, default=50)
    a = ap.parse_args()
    cv2.setNumThreads(1)
    img = cv2.imread(a.image, cv2.IMREAD_GRAYSCALE)
    if img is None:
        sys.exit(f"{a.image}: cannot read the image")
    m = np.float32([[1, 0, 2.3], [0, 1, -1.4]])
    moved = cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)
    pts = cv2.goodFeaturesToTrack(img, a.points, 0.001, 3).astype(np.float32)
    times = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        p1, st, _ = cv2.calcOpticalFlowPyrLK(img, moved, pts, None, winSize=(21, 21), maxLevel=3)
        times.append((time.perf_counter() - t) * 1e3)
    err = np.hypot(p1[:, 0, 0] - pts[:, 0, 0] - 2.3, p1[:, 0, 1] - pts[:, 0, 1] + 1.4)[st[:, 0] == 1]
    print(f"opencv {cv2.__version__} calcOpticalFlowPyrLK 21x21, 3 levels, 1 thread: "
          f"{len(pts)} points, {int(st.sum())} tracked, median {statistics.median(times):.2f} ms, "
          f"end-point error median {np.median(err):.4f} px")


if __name__ == "__main__":
    main()
