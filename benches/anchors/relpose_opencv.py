"""OpenCV's essential-matrix pipeline on image pairs, the side-by-side anchor of the fidelity harness.

Usage: relpose_opencv.py IN.json OUT.json

IN.json: {"pairs": [{"a": path, "b": path, "K_a": [9], "K_b": [9], "dist_a": [5], "dist_b": [5]}, ...]}
(K row-major, OpenCV distortion k1 k2 p1 p2 k3). For every pair: SIFT (cv2.SIFT_create, default
parameters), brute-force L2 kNN with Lowe's ratio 0.8 (the topomap default), undistorted normalized
points, cv2.findEssentialMat (RANSAC, prob 0.999, threshold 1 px in normalized units of the mean
focal length) and cv2.recoverPose. OUT.json: a list, per pair, of {"R": [9], "t": [3], "matches":
n, "inliers": m} (X_b = R X_a + t) or null when no essential matrix was found. Single-threaded.
"""
import json
import sys

import cv2
import numpy as np

cv2.setNumThreads(1)


def features(path, cache):
    if path not in cache:
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise SystemExit(f"relpose_opencv: cannot read {path}")
        kp, desc = cv2.SIFT_create().detectAndCompute(img, None)
        cache[path] = (np.array([k.pt for k in kp], dtype=np.float64), desc)
    return cache[path]


def main():
    src, dst = sys.argv[1], sys.argv[2]
    with open(src) as f:
        pairs = json.load(f)["pairs"]
    cache = {}
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    out = []
    for p in pairs:
        pa, da = features(p["a"], cache)
        pb, db = features(p["b"], cache)
        if da is None or db is None or len(da) < 2 or len(db) < 2:
            out.append(None)
            continue
        knn = matcher.knnMatch(da, db, k=2)
        good = [m[0] for m in knn if len(m) == 2 and m[0].distance < 0.8 * m[1].distance]
        if len(good) < 5:
            out.append(None)
            continue
        ka = np.array(p["K_a"], dtype=np.float64).reshape(3, 3)
        kb = np.array(p["K_b"], dtype=np.float64).reshape(3, 3)
        xa = cv2.undistortPoints(pa[[m.queryIdx for m in good]].reshape(-1, 1, 2), ka, np.array(p["dist_a"]))
        xb = cv2.undistortPoints(pb[[m.trainIdx for m in good]].reshape(-1, 1, 2), kb, np.array(p["dist_b"]))
        f = 0.25 * (ka[0, 0] + ka[1, 1] + kb[0, 0] + kb[1, 1])
        e, mask = cv2.findEssentialMat(xa, xb, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=1.0 / f)
        if e is None or e.shape[0] < 3:
            out.append(None)
            continue
        e = e[:3]  # several solutions come stacked; OpenCV's recoverPose takes the first
        _, r, t, mask2 = cv2.recoverPose(e, xa, xb, np.eye(3), mask=mask)
        out.append({
            "R": r.reshape(-1).tolist(),
            "t": t.reshape(-1).tolist(),
            "matches": len(good),
            "inliers": int((mask2 > 0).sum()),
        })
    with open(dst, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
