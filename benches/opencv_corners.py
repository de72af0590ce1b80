#!/usr/bin/env python3
"""OpenCV's corner detectors on every PNG of DIR/frames, for examples/corner_suite.rs to score
beside agv's own (the same frames, the same truth):

    python3 benches/opencv_corners.py DIR

Writes DIR/opencv/NAME.json per frame: {"harris": [[x, y], ...], "shi-tomasi": [...],
"fast": [...]}, pixel centres at integers (OpenCV's convention and agv's), at most 500 each:
- harris: cornerHarris (block 5, Sobel 3, k 0.04), 3 x 3 non-maximum suppression, threshold at
  1% of the maximum, the 500 strongest, then cornerSubPix (9 x 9 window, as agv's refinement);
- shi-tomasi: goodFeaturesToTrack (quality 0.01, min distance 3), then cornerSubPix;
- fast: FAST-9 (threshold 20, non-maximum suppression), the 500 strongest, whole pixels.
Needs opencv-python-headless and numpy (scripts/setup.sh --bench).
"""
import json
import os
import sys

import cv2
import numpy as np

MAX = 500
SUBPIX = dict(winSize=(4, 4), zeroZone=(-1, -1),
              criteria=(cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01))


def harris(gray, f):
    r = cv2.cornerHarris(f, 5, 3, 0.04)
    dil = cv2.dilate(r, np.ones((3, 3), np.uint8))
    keep = (r == dil) & (r > 0.01 * r.max())
    ys, xs = np.nonzero(keep)
    order = np.argsort(-r[ys, xs], kind="stable")[:MAX]
    pts = np.stack([xs[order], ys[order]], axis=1).astype(np.float32).reshape(-1, 1, 2)
    if len(pts):
        pts = cv2.cornerSubPix(gray, pts, **SUBPIX)
    return pts.reshape(-1, 2).tolist()


def shi_tomasi(gray):
    pts = cv2.goodFeaturesToTrack(gray, MAX, 0.01, 3)
    if pts is None:
        return []
    pts = cv2.cornerSubPix(gray, pts.astype(np.float32), **SUBPIX)
    return pts.reshape(-1, 2).tolist()


def fast(gray):
    kps = cv2.FastFeatureDetector_create(threshold=20, nonmaxSuppression=True).detect(gray)
    kps = sorted(kps, key=lambda k: -k.response)[:MAX]
    return [[k.pt[0], k.pt[1]] for k in kps]


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    d = sys.argv[1]
    src, dst = os.path.join(d, "frames"), os.path.join(d, "opencv")
    if not os.path.isdir(src):
        sys.exit(f"{src}: no such directory (examples/corner_suite.rs --opencv {d} writes it)")
    os.makedirs(dst, exist_ok=True)
    cv2.setNumThreads(1)
    names = sorted(n for n in os.listdir(src) if n.endswith(".png"))
    for n in names:
        gray = cv2.imread(os.path.join(src, n), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            sys.exit(f"{os.path.join(src, n)}: cannot read the image")
        out = {"harris": harris(gray, gray.astype(np.float32)),
               "shi-tomasi": shi_tomasi(gray), "fast": fast(gray)}
        with open(os.path.join(dst, n[:-4] + ".json"), "w") as fh:
            json.dump(out, fh)
    print(f"opencv {cv2.__version__}: {len(names)} frames -> {dst}", file=sys.stderr)


if __name__ == "__main__":
    main()
