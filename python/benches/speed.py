"""The Python package's speed, side by side in one run (issue 16's targets; results in
benches/README.md, section "Python").

1. **Wrapper overhead.** The Rust time of the same call on the same input, measured by the
   benchmark binaries of `topomap-benches`, against the time of the Python call:
   - `verify`: the five-point verifier on the benchmark's fixed-seed scenes with N = 500
     correspondences (`anchor_export` writes them, `anchor_topomap --task five-point --n 500`
     times the Rust call, median of REPEATS per scene), the same scenes and seeds from Python;
   - `extract`: SIFT on the TUM fr3 frame (640×480; `anchor_sift` times the Rust call on one
     thread), from Python on a float32 array and on a uint8 array.
2. **A KITTI-sized pair against OpenCV's Python pipeline**: two Strecha fountain views cropped to
   1242×375 (KITTI's frame size), from PNG files: topomap `extract` ×2 + `match` + `verify`
   (five-point) against `cv2.SIFT_create().detectAndCompute` ×2 + `BFMatcher.knnMatch` (ratio 0.8)
   + `findEssentialMat` (RANSAC, 0.999, 1 px) + `recoverPose`; both on one thread
   (RAYON_NUM_THREADS=1, cv2.setNumThreads(1)), with the rotation error of each against the
   ground truth.

Every round runs the Rust side and then the Python side; the table gives the median over ROUNDS
rounds of each round's median time, and the median of the per-round ratios (each ratio compares
two measurements taken seconds apart, which matters on a shared, noisy machine). Usage (after `bash python/run_tests.sh`, whose virtualenv has
topomap, numpy and OpenCV):

    RAYON_NUM_THREADS=1 target/python-venv/bin/python python/benches/speed.py [--rounds 3]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import topomap

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
BIN = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release"
TUM_FRAME = DATA / "tum_fr3_long_office_household_sparse/rgb/1341847980.722988.png"
FOUNTAIN = DATA / "strecha_mvs/fountain-P11"
KITTI_SIZE = (1242, 375)


def times_of(f, repeats):
    """Wall times of `repeats` calls of `f()` after one warm-up, milliseconds."""
    f()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append((time.perf_counter() - t) * 1e3)
    return times


def median_time(f, repeats):
    """Median wall time of `f()` over `repeats` calls after one warm-up, milliseconds."""
    return statistics.median(times_of(f, repeats))


def camera_of(record):
    if record["model"] != "pinhole":
        raise SystemExit(f"speed.py: a {record['model']} scene in the five-point task")
    k = record["k"]
    return topomap.Camera.pinhole(
        fx=k[0][0], fy=k[1][1], cx=k[0][2], cy=k[1][2],
        width=record["width"], height=record["height"],
    )


def verify_round(scenes_dir, scenes, repeats):
    """(Rust ms, Python ms, outcomes agree, Rust min ms, Python min ms): medians over the
    five-point N = 500 scenes of each scene's median (and of each scene's fastest call)."""
    out = scenes_dir / "rust.json"
    subprocess.run(
        [str(BIN / "anchor_topomap"), str(scenes_dir), "--task", "five-point", "--n", "500",
         "--no-extras", "--repeats", str(repeats), "--results", out.name],
        check=True, stdout=subprocess.DEVNULL,
    )
    rust = {r["index"]: r for r in json.loads(out.read_text())["runs"]}
    rust_ms, py_ms, agree, rust_min, py_min = [], [], True, [], []
    for s in scenes:
        cam = camera_of(s["camera"])
        pa = np.asarray(s["pixels_a"], dtype=np.float64)
        pb = np.asarray(s["pixels_b"], dtype=np.float64)

        def call():
            return topomap.verify(pa, pb, cam, cam, verifier=s["verifier"],
                                  seed=s["verify_seed"])

        times = times_of(call, repeats)
        py_ms.append(statistics.median(times))
        py_min.append(min(times))
        rust_ms.append(rust[s["index"]]["median_ms"])
        rust_min.append(min(rust[s["index"]]["times_ms"]))
        agree &= call().outcome.replace("_", "") == rust[s["index"]]["outcome"].lower()
    med = statistics.median
    return med(rust_ms), med(py_ms), agree, med(rust_min), med(py_min)


def extract_round(work, repeats):
    """(Rust ms, Python float32 ms, Python uint8 ms, features agree, Rust min ms, Python float32
    min ms, Python uint8 min ms) for the TUM frame."""
    line = subprocess.run(
        [str(BIN / "anchor_sift"), str(work / "sift"), str(repeats), str(TUM_FRAME)],
        check=True, capture_output=True, text=True,
    ).stdout.strip().splitlines()[-1]
    rust = json.loads(line)
    image = topomap.read_image(TUM_FRAME)
    as_u8 = np.round(image * 255).astype(np.uint8)
    f32 = times_of(lambda: topomap.extract(image), repeats)
    u8 = times_of(lambda: topomap.extract(as_u8), repeats)
    same = len(topomap.extract(image)) == rust["features"]
    med = statistics.median
    return (rust["median_ms"], med(f32), med(u8), same, min(rust["times_ms"]), min(f32),
            min(u8))


def read_camera(path):
    rows = [list(map(float, line.split())) for line in path.read_text().split("\n") if line.strip()]
    k = np.array(rows[0:3])
    r_c2w = np.array(rows[4:7])
    return k, r_c2w


def kitti_pair(work):
    """Two fountain views cropped to KITTI's size, as PNG files, with the cropped K and the
    true rotation from A's camera frame to B's."""
    import cv2

    out = []
    for name in ("0004.jpg", "0005.jpg"):
        img = cv2.imread(str(FOUNTAIN / "images" / name), cv2.IMREAD_GRAYSCALE)
        h, w = img.shape
        x0, y0 = (w - KITTI_SIZE[0]) // 2, (h - KITTI_SIZE[1]) // 2
        crop = img[y0:y0 + KITTI_SIZE[1], x0:x0 + KITTI_SIZE[0]]
        path = work / f"kitti_{name[:4]}.png"
        cv2.imwrite(str(path), crop)
        k, r = read_camera(FOUNTAIN / "gt_dense_cameras" / f"{name}.camera")
        k = k.copy()
        k[0, 2] -= x0
        k[1, 2] -= y0
        out.append((path, k, r))
    (pa, ka, ra), (pb, kb, rb) = out
    return pa, pb, ka, rb.T @ ra


def rotation_error_deg(r, truth):
    c = (np.trace(r.T @ truth) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def kitti_round(pa, pb, k, truth, repeats):
    """(topomap ms, OpenCV ms, topomap rotation error °, OpenCV rotation error °)."""
    import cv2

    cv2.setNumThreads(1)
    cam = topomap.Camera.pinhole(fx=k[0, 0], fy=k[1, 1], cx=k[0, 2], cy=k[1, 2],
                                 width=KITTI_SIZE[0], height=KITTI_SIZE[1])

    def ours():
        fa, fb = topomap.extract(pa), topomap.extract(pb)
        m = topomap.match(fa, fb, ratio=0.8)
        xa = fa.keypoints[m[:, 0], :2].astype(np.float64)
        xb = fb.keypoints[m[:, 1], :2].astype(np.float64)
        return topomap.verify(xa, xb, cam, cam, verifier="five-point", seed=0)

    sift = cv2.SIFT_create()
    bf = cv2.BFMatcher(cv2.NORM_L2)

    def theirs():
        a = cv2.imread(str(pa), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(pb), cv2.IMREAD_GRAYSCALE)
        ka_, da = sift.detectAndCompute(a, None)
        kb_, db = sift.detectAndCompute(b, None)
        good = [m for m, n in bf.knnMatch(da, db, k=2) if m.distance < 0.8 * n.distance]
        xa = np.float64([ka_[m.queryIdx].pt for m in good])
        xb = np.float64([kb_[m.trainIdx].pt for m in good])
        e, _ = cv2.findEssentialMat(xa, xb, k, method=cv2.RANSAC, prob=0.999, threshold=1.0)
        _, r, t, _ = cv2.recoverPose(e[:3], xa, xb, k)
        return r

    t_ours = median_time(ours, repeats)
    t_theirs = median_time(theirs, repeats)
    v = ours()
    err_ours = rotation_error_deg(v.R, truth) if v.R is not None else float("nan")
    return t_ours, t_theirs, err_ours, rotation_error_deg(theirs(), truth), v.outcome


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--scenes", type=int, default=8)
    args = parser.parse_args()
    if os.environ.get("RAYON_NUM_THREADS") != "1":
        raise SystemExit("speed.py: run with RAYON_NUM_THREADS=1 (one thread, as the Rust side)")
    for p in (TUM_FRAME, FOUNTAIN):
        if not p.exists():
            raise SystemExit(f"speed.py: {p} is absent (../shared/data)")
    subprocess.run(
        ["cargo", "build", "--release", "-q", "-p", "topomap-benches", "--bin", "anchor_export",
         "--bin", "anchor_topomap", "--bin", "anchor_sift"],
        check=True, cwd=ROOT,
    )
    rows = {k: [] for k in ("verify", "extract", "kitti")}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        subprocess.run([str(BIN / "anchor_export"), str(work), "--scenes", str(args.scenes)],
                       check=True, stdout=subprocess.DEVNULL)
        manifest = json.loads((work / "manifest.json").read_text())
        scenes = [json.loads((work / e["file"]).read_text()) for e in manifest["entries"]
                  if e["task"] == "five-point" and e["n"] == 500]
        pa, pb, k, truth = kitti_pair(work)
        for r in range(args.rounds):
            load = Path("/proc/loadavg").read_text().split()[0]
            rows["verify"].append(verify_round(work, scenes, args.repeats))
            rows["extract"].append(extract_round(work, args.repeats))
            rows["kitti"].append(kitti_round(pa, pb, k, truth, args.repeats))
            print(f"round {r + 1}/{args.rounds} (load {load}): verify {rows['verify'][-1][:2]}, "
                  f"extract {rows['extract'][-1][:3]}, kitti {rows['kitti'][-1][:2]}",
                  file=sys.stderr)

    def med(key, i):
        return statistics.median(x[i] for x in rows[key])

    def ratio(key, i, j):
        """Median over the rounds of row[i] / row[j] − 1, in per cent."""
        return 100 * (statistics.median(x[i] / x[j] for x in rows[key]) - 1)

    print(f"Median over {args.rounds} rounds of per-round medians ({args.repeats} repeats), "
          "one thread, milliseconds.\n")
    print("| call | Rust median | Python median | overhead (median of per-round ratios) "
          "| Rust fastest | Python fastest | overhead (fastest) | same result |")
    print("|---|---|---|---|---|---|---|---|")
    rv, pv = med("verify", 0), med("verify", 1)
    rvm, pvm = min(x[3] for x in rows["verify"]), min(x[4] for x in rows["verify"])
    print(f"| verify five-point N = 500 ({len(scenes)} scenes) | {rv:.3f} | {pv:.3f} | "
          f"{ratio('verify', 1, 0):+.1f} % | {rvm:.3f} | {pvm:.3f} | "
          f"{100 * (pvm / rvm - 1):+.1f} % | {all(x[2] for x in rows['verify'])} |")
    re_ = med("extract", 0)
    rem = min(x[4] for x in rows["extract"])
    same = all(x[3] for x in rows["extract"])
    for label, i, j in (("float32", 1, 5), ("uint8", 2, 6)):
        pm = min(x[j] for x in rows["extract"])
        print(f"| extract 640×480, {label} array | {re_:.2f} | {med('extract', i):.2f} | "
              f"{ratio('extract', i, 0):+.1f} % | {rem:.2f} | {pm:.2f} | "
              f"{100 * (pm / rem - 1):+.1f} % | {same} |")
    to, tc = med("kitti", 0), med("kitti", 1)
    print("\n| KITTI-sized pair (1242×375, fountain 4–5) | topomap | OpenCV | ratio |")
    print("|---|---|---|---|")
    print(f"| extract ×2 + match + verify, ms | {to:.1f} | {tc:.1f} | "
          f"{1 + ratio('kitti', 0, 1) / 100:.2f} |")
    print(f"| rotation error vs ground truth, ° | {med('kitti', 2):.3f} | {med('kitti', 3):.3f} "
          f"| outcome {rows['kitti'][-1][4]} |")


if __name__ == "__main__":
    main()
