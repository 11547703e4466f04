#!/usr/bin/env python3
"""FLANN (OpenCV FlannBasedMatcher, randomized kd-trees) recall and time on raw SIFT descriptors.

Usage: kdtree_flann.py DIR [--trees 4] [--checks 16,32,64,128,256] [--repeats 5]

DIR holds train.u8 and query.u8 (n x 128 bytes each, as written for TOPOMAP_KD_DESC). The exact
two nearest neighbours are computed with numpy (float64 Gram trick, ties by lower train index,
verified by exact integer distances). One OpenCV thread (cv2.setNumThreads(1)). For each `checks`
the table gives the median (and min) over repeats of the build time (knnMatch on a fresh matcher
includes building the trees: we time `add`+`train` separately), the query time, and:

- recall@both: fraction of queries whose returned first AND second neighbours are the exact
  first and second train indices;
- recall@1: fraction whose first neighbour is the exact first;
- false accepts (ratio 0.8): queries accepted by the ratio test on FLANN's distances but not by
  the exact ratio test, or accepted by both but matched to a different train index, as a fraction
  of the exact accepts.
"""
import argparse
import os
import time

import cv2
import numpy as np


def load(path):
    b = np.fromfile(path, dtype=np.uint8)
    return b.reshape(-1, 128)


def exact_knn2(q, t):
    qi = q.astype(np.int64)
    ti = t.astype(np.int64)
    tn = (ti * ti).sum(1)
    out_i = np.zeros((len(q), 2), np.int64)
    out_d = np.zeros((len(q), 2), np.int64)
    for s in range(0, len(q), 256):
        qb = qi[s:s + 256]
        d = (qb * qb).sum(1)[:, None] + tn[None, :] - 2 * (qb @ ti.T)  # exact integers
        o = np.argsort(d, axis=1, kind="stable")[:, :2]
        out_i[s:s + 256] = o
        out_d[s:s + 256] = np.take_along_axis(d, o, 1)
    return out_i, out_d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--trees", type=int, default=4)
    ap.add_argument("--checks", default="16,32,64,128,256")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ratio", type=float, default=0.8)
    a = ap.parse_args()
    cv2.setNumThreads(1)
    train = load(os.path.join(a.dir, "train.u8"))
    query = load(os.path.join(a.dir, "query.u8"))
    ei, ed = exact_knn2(query, train)
    r2 = a.ratio * a.ratio
    ex_acc = ed[:, 0] < r2 * ed[:, 1]
    t0 = time.perf_counter()
    bf = cv2.BFMatcher(cv2.NORM_L2)
    bf.knnMatch(query.astype(np.float32), train.astype(np.float32), k=2)
    t_bf = time.perf_counter() - t0
    print(f"train {len(train)} query {len(query)} exact accepts {ex_acc.sum()} "
          f"(cv2.BFMatcher one thread: {t_bf * 1e3:.1f} ms)")
    print(f"{'checks':>6} {'rec@both':>8} {'rec@1':>6} {'fa%':>5} {'build ms':>9} {'query ms':>9} "
          f"{'total ms':>9} {'(min total)':>11}")
    qf = query.astype(np.float32)
    tf = train.astype(np.float32)
    for checks in [int(c) for c in a.checks.split(",")]:
        tb, tq, tt = [], [], []
        res = None
        for _ in range(a.repeats):
            m = cv2.FlannBasedMatcher(dict(algorithm=1, trees=a.trees), dict(checks=checks))
            t0 = time.perf_counter()
            m.add([tf])
            m.train()
            t1 = time.perf_counter()
            res = m.knnMatch(qf, k=2)
            t2 = time.perf_counter()
            tb.append(t1 - t0)
            tq.append(t2 - t1)
            tt.append(t2 - t0)
        fi = np.array([r[0].trainIdx if len(r) > 0 else -1 for r in res])
        si = np.array([r[1].trainIdx if len(r) > 1 else -1 for r in res])
        fd = np.array([r[0].distance if len(r) > 0 else np.inf for r in res], np.float64)
        sd = np.array([r[1].distance if len(r) > 1 else np.inf for r in res], np.float64)
        both = np.mean((fi == ei[:, 0]) & (si == ei[:, 1]))
        first = np.mean(fi == ei[:, 0])
        acc = fd < a.ratio * sd
        fa = np.sum(acc & (~ex_acc | (fi != ei[:, 0]))) / max(1, ex_acc.sum())
        print(f"{checks:>6} {both:>8.3f} {first:>6.3f} {100 * fa:>5.2f} {np.median(tb) * 1e3:>9.1f} "
              f"{np.median(tq) * 1e3:>9.1f} {np.median(tt) * 1e3:>9.1f} {min(tt) * 1e3:>11.1f}")


if __name__ == "__main__":
    main()
