#!/usr/bin/env python3
"""Side-by-side SIFT quality and speed: topomap-features vs OpenCV's cv2.SIFT_create().

Both libraries extract from the same image files; the metrics below are computed by this one
script for both, from the keypoints and descriptors each wrote, so the comparison is like for like.

Pairs (../shared/data): graf1→graf3, boat img1→img2/3/4 and the 16 magsac_homogr pairs, each with
its ground-truth homography A→B (magsac's X_model.txt maps B→A and is inverted here).
- correct matches: Lowe ratio 0.8 on exact nearest / second-nearest (squared Euclidean on the u8
  descriptors, query = image A), correct when |H·a − b| < 3 px;
- repeatability: keypoints of A that map by H inside B, and of B that map by H⁻¹ inside A (the
  common region); repeated = min(#A with a B keypoint within 3 px of H·a, #B with an H·a within
  3 px) (one to one, so it never exceeds either side); repeatability = repeated /
  min(common A, common B), in percent.
Speed: single-threaded extraction (cv2.setNumThreads(1); topomap in a 1-thread rayon pool),
median of REPEATS runs after a warm-up, on a 640×480 image (a TUM fr3 frame) and a 1024×256
panorama-sized image (a 4:1 band of boat img1 resized; topomap extracts it as a wrapping panorama,
file name contains "pano").

Usage: benches/anchors/sift_compare.py OUT_DIR  (run from benches/anchors/run_sift.sh)
"""
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
DATA = ROOT.parent / "shared" / "data"
REPEATS = int(os.environ.get("REPEATS", "7"))
TOL_PX = 3.0
RATIO = 0.8


def gt_pairs():
    pairs = []
    fs = cv2.FileStorage(str(DATA / "opencv_samples_pairs" / "H1to3p.xml"), cv2.FILE_STORAGE_READ)
    h = fs.getFirstTopLevelNode().mat()
    pairs.append(("graf1-3", DATA / "opencv_samples_pairs" / "graf1.png",
                  DATA / "opencv_samples_pairs" / "graf3.png", h))
    boat = DATA / "oxford_affine_boat"
    for n in (2, 3, 4):
        h = np.loadtxt(boat / f"H1to{n}p")
        pairs.append((f"boat1-{n}", boat / "img1.pgm", boat / f"img{n}.pgm", h))
    mh = DATA / "magsac_homogr"
    for model in sorted(mh.glob("*_model.txt")):
        name = model.name[: -len("_model.txt")]
        a = [p for p in mh.glob(name + "A.*")]
        b = [p for p in mh.glob(name + "B.*")]
        if len(a) != 1 or len(b) != 1:
            continue
        h_ba = np.loadtxt(model).reshape(3, 3)
        pairs.append((name, a[0], b[0], np.linalg.inv(h_ba)))
    return pairs


def gray(path):
    """Grey as both libraries see it: OpenCV's imread grey (Rec.601, rounded to u8)."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise SystemExit(f"cannot read {path}")
    return img


def project(h, pts):
    p = np.hstack([pts, np.ones((len(pts), 1))]) @ h.T
    return p[:, :2] / p[:, 2:3]


def inside(pts, shape):
    hgt, wid = shape
    return (pts[:, 0] >= 0) & (pts[:, 0] <= wid - 1) & (pts[:, 1] >= 0) & (pts[:, 1] <= hgt - 1)


def knn2(q, t):
    q = q.astype(np.float32)
    t = t.astype(np.float32)
    d = (q * q).sum(1)[:, None] + (t * t).sum(1)[None, :] - 2.0 * q @ t.T
    idx = np.argsort(d, axis=1, kind="stable")[:, :2]
    rows = np.arange(len(q))[:, None]
    return idx, d[rows, idx]


def metrics(kp_a, desc_a, kp_b, desc_b, h, shape_a, shape_b):
    if len(kp_a) < 2 or len(kp_b) < 2:
        return 0, 0.0, 0
    idx, d = knn2(desc_a, desc_b)
    ok = d[:, 0] < (RATIO * RATIO) * d[:, 1]
    pa = kp_a[ok]
    pb = kp_b[idx[ok, 0]]
    err = np.linalg.norm(project(h, pa) - pb, axis=1)
    correct = int((err < TOL_PX).sum())
    # Repeatability in the common region.
    a_in = inside(project(h, kp_a), shape_b)
    b_in = inside(project(np.linalg.inv(h), kp_b), shape_a)
    ma = project(h, kp_a[a_in])
    nb = kp_b[b_in]
    if len(ma) == 0 or len(nb) == 0:
        return correct, 0.0, int(ok.sum())
    def covered(p, q):
        """How many points of p have a point of q within TOL_PX."""
        n = 0
        for chunk in np.array_split(np.arange(len(p)), max(1, len(p) // 2000)):
            dd = ((p[chunk, None, :] - q[None, :, :]) ** 2).sum(-1)
            n += int((dd.min(1) < TOL_PX * TOL_PX).sum())
        return n

    # One to one: a keypoint can repeat at most one other, so the count is bounded by both sides.
    repeated = min(covered(ma, nb), covered(nb, ma))
    rep = 100.0 * repeated / min(len(ma), len(nb))
    return correct, rep, int(ok.sum())


def opencv_extract(img):
    sift = cv2.SIFT_create()
    kps, desc = sift.detectAndCompute(img, None)
    pts = np.array([k.pt for k in kps], dtype=np.float64).reshape(-1, 2)
    if desc is None:
        desc = np.zeros((0, 128), np.float32)
    return pts, np.clip(np.round(desc), 0, 255).astype(np.uint8)


def opencv_time(img):
    sift = cv2.SIFT_create()
    sift.detectAndCompute(img, None)
    times = []
    for _ in range(REPEATS):
        t = time.perf_counter()
        sift.detectAndCompute(img, None)
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def read_ours(out, name):
    kp = np.fromfile(out / f"{name}.kp", dtype="<f4").reshape(-1, 5)
    desc = np.fromfile(out / f"{name}.desc", dtype=np.uint8).reshape(-1, 128)
    return kp[:, :2].astype(np.float64), desc


def main():
    out = Path(sys.argv[1] if len(sys.argv) > 1 else HERE / "out" / "sift")
    out.mkdir(parents=True, exist_ok=True)
    cv2.setNumThreads(1)
    if not DATA.exists():
        raise SystemExit(f"{DATA} is absent: the SIFT comparison needs ../shared/data")
    pairs = gt_pairs()
    # Every image once, as an 8-bit grey PNG both sides read (same pixels for both).
    imgs = {}
    for name, a, b, _ in pairs:
        for p in (a, b):
            stem = p.parent.name + "_" + p.stem
            if stem not in imgs:
                g = gray(p)
                dst = out / f"{stem}.png"
                cv2.imwrite(str(dst), g)
                imgs[stem] = (dst, g)
    # Timing images.
    tum = sorted((DATA / "tum_fr3_long_office_household_sparse").rglob("*.png"))
    tum = [p for p in tum if "depth" not in str(p)]
    g640 = cv2.resize(gray(tum[0]), (640, 480), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(out / "time_640x480.png"), g640)
    src = gray(DATA / "oxford_affine_boat" / "img1.pgm")
    top = (src.shape[0] - src.shape[1] // 4) // 2
    pano = cv2.resize(src[top : top + src.shape[1] // 4], (1024, 256), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(out / "time_pano_1024x256.png"), pano)
    timing = {"time_640x480": g640, "time_pano_1024x256": pano}

    ours_bin = ROOT / "target" / "release" / "anchor_sift"
    ours_t = {}
    for files, repeats in (([str(v[0]) for v in imgs.values()], 0),
                           ([str(out / f"{k}.png") for k in timing], REPEATS)):
        res = subprocess.run([str(ours_bin), str(out / "ours"), str(repeats), *files],
                             check=True, capture_output=True, text=True)
        for line in res.stdout.splitlines():
            j = json.loads(line)
            ours_t[j["image"]] = j

    rows = []
    for name, a, b, h in pairs:
        sa, sb = a.parent.name + "_" + a.stem, b.parent.name + "_" + b.stem
        ga, gb = imgs[sa][1], imgs[sb][1]
        ka, da = opencv_extract(ga)
        kb, db = opencv_extract(gb)
        cv_c, cv_r, cv_m = metrics(ka, da, kb, db, h, ga.shape, gb.shape)
        ka, da = read_ours(out / "ours", sa)
        kb, db = read_ours(out / "ours", sb)
        us_c, us_r, us_m = metrics(ka, da, kb, db, h, ga.shape, gb.shape)
        rows.append(dict(pair=name, ours_correct=us_c, opencv_correct=cv_c, ours_rep=us_r,
                         opencv_rep=cv_r, ours_matches=us_m, opencv_matches=cv_m,
                         ours_features=(len(ka), len(kb))))
    times = []
    for k, g in timing.items():
        times.append(dict(image=k, size=f"{g.shape[1]}x{g.shape[0]}", opencv_ms=opencv_time(g),
                          ours_ms=ours_t[k]["median_ms"], ours_features=ours_t[k]["features"],
                          opencv_features=len(opencv_extract(g)[0])))
    (out / "summary.json").write_text(json.dumps({"pairs": rows, "times": times}, indent=1))

    print("| pair | correct ours | correct OpenCV | ours ≥ OpenCV | repeat. ours % | repeat. OpenCV % | Δ pp |")
    print("|---|---:|---:|:-:|---:|---:|---:|")
    for r in rows:
        d = r["ours_rep"] - r["opencv_rep"]
        print(f"| {r['pair']} | {r['ours_correct']} | {r['opencv_correct']} | "
              f"{'yes' if r['ours_correct'] >= r['opencv_correct'] else 'no'} | {r['ours_rep']:.1f} | "
              f"{r['opencv_rep']:.1f} | {d:+.1f} |")
    print()
    print("| image | ours ms (1 thread) | OpenCV ms (1 thread) | ratio | features ours / OpenCV |")
    print("|---|---:|---:|---:|---:|")
    for t in times:
        print(f"| {t['size']} | {t['ours_ms']:.1f} | {t['opencv_ms']:.1f} | "
              f"{t['ours_ms'] / t['opencv_ms']:.2f} | {t['ours_features']} / {t['opencv_features']} |")


if __name__ == "__main__":
    main()
