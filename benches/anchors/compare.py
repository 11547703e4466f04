#!/usr/bin/env python3
"""Side-by-side comparison of topomap's verifiers with OpenCV (USAC) and PoseLib.

Usage:
    compare.py run <outdir> [--repeats R] [--topomap-bin PATH]
                                              run the anchors on <outdir>'s scenes, print a table,
                                              write <outdir>/anchor_results.json; with --topomap-bin
                                              (the anchor_topomap binary) topomap is timed again per
                                              (task, N) group right next to the anchors
    compare.py summary <outdir> [<outdir>...] median over several runs of the per-run numbers

<outdir> holds what `anchor_export` (manifest.json, scenes/*.json) and `anchor_topomap`
(topomap_results.json) wrote. Every library is timed the same way: one warm-up call, then R
repeats of the call alone (time.perf_counter around the library call, inputs prepared before),
the median per scene, then the median over the scenes of a task and size. With --topomap-bin the
topomap times in the table come from anchor_topomap runs made per (task, N) group, alternately just
before and just after the anchors of that group, so that both see the same machine load. One thread
(cv2.setNumThreads(1); OMP/BLAS threads 1; PoseLib is single-threaded).

Settings (chosen to match topomap's verifiers; see README.md, "Comparability"):
- E, OpenCV: cv2.findEssentialMat(pixels, K, method=USAC_MAGSAC, prob=0.999, threshold=1.5 px,
  maxIters=10000) + cv2.recoverPose(E, pixels, K, mask). OpenCV divides the pixel threshold by
  the focal length (Sampson error on normalized coordinates). Timed together (topomap's verify
  also returns the pose); findEssentialMat alone is recorded too.
- E, PoseLib: poselib.estimate_relative_pose(pixels, PINHOLE camera dicts,
  {max_epipolar_error: 1.5}) with PoseLib's other defaults (success_prob 0.9999,
  min_iterations 1000, dyn_num_trials_mult 3), and a "matched stop" variant with topomap's
  stopping rule (success_prob 0.999, min_iterations 0, dyn_num_trials_mult 1, max_iterations
  10000).
- F: cv2.findFundamentalMat(USAC_FM_8PTS, 1.5 px, 0.999, 10000); poselib.estimate_fundamental
  ({max_epipolar_error: 1.5}).
- H: cv2.findHomography(USAC_MAGSAC, 6 px, maxIters=10000, confidence=0.999);
  poselib.estimate_homography({max_reproj_error: 6}).
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import poselib  # noqa: E402

cv2.setNumThreads(1)

CONFIDENCE = 0.999
MAX_ITERS = 10000
POSELIB_MATCHED = {
    "success_prob": CONFIDENCE,
    "min_iterations": 0,
    "dyn_num_trials_mult": 1.0,
    "max_iterations": MAX_ITERS,
}
LIBS = ("topomap", "opencv", "poselib", "poselib_matched")

# Targets of the issue (time ratios are topomap / anchor).
TARGET_ROT_DEG = {500: 0.026, 2000: 0.014}
TARGET_TRANS_DEG = {500: 0.12, 2000: 0.08}
TARGET_SOLVER_US = {"five_point": 6.0, "eight_point_f": 3.0, "planar_4pt": 0.5}


# ------------------------------------------------------------------------------------------------
# Error measures (the same formulas as topomap_traits::RelativePose and topomap_conformance::scene)
# ------------------------------------------------------------------------------------------------


def rotation_error_deg(r1, r2):
    d = np.linalg.norm(np.asarray(r1) - np.asarray(r2))
    return math.degrees(2.0 * math.asin(min(1.0, d / (2.0 * math.sqrt(2.0)))))


def translation_error_deg(t1, t2):
    a = np.asarray(t1, dtype=float).ravel()
    b = np.asarray(t2, dtype=float).ravel()
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    return math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), float(a @ b)))


def homogeneous(p):
    return np.hstack([p, np.ones((p.shape[0], 1))])


def sampson_px(f, a, b):
    """Sampson distance (pixels, not squared) of every pair under F."""
    pa, pb = homogeneous(a), homogeneous(b)
    fa = pa @ f.T
    ftb = pb @ f
    e = np.sum(pb * fa, axis=1)
    den = fa[:, 0] ** 2 + fa[:, 1] ** 2 + ftb[:, 0] ** 2 + ftb[:, 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, np.abs(e) / np.sqrt(den), np.where(e == 0, 0.0, np.inf))


def transfer_px(h, a, b):
    """Symmetric transfer distance sqrt((d(b,Ha)^2 + d(a,H^-1 b)^2)/2), pixels."""
    try:
        hinv = np.linalg.inv(h)
    except np.linalg.LinAlgError:
        return np.full(a.shape[0], np.inf)

    def apply(m, p):
        q = homogeneous(p) @ m.T
        with np.errstate(divide="ignore", invalid="ignore"):
            return q[:, :2] / q[:, 2:3]

    d1 = np.sum((b - apply(h, a)) ** 2, axis=1)
    d2 = np.sum((a - apply(hinv, b)) ** 2, axis=1)
    return np.sqrt((d1 + d2) / 2.0)


def precision_recall(found, truth):
    found = np.asarray(found, dtype=bool)
    truth = np.asarray(truth, dtype=bool)
    tp = int(np.sum(found & truth))
    fp = int(np.sum(found & ~truth))
    fn = int(np.sum(~found & truth))
    precision = 1.0 if tp + fp == 0 else tp / (tp + fp)
    recall = 1.0 if tp + fn == 0 else tp / (tp + fn)
    return precision, recall


# ------------------------------------------------------------------------------------------------
# Anchors
# ------------------------------------------------------------------------------------------------


def timed(fn, repeats):
    """One warm-up call, then `repeats` timed calls; returns (median ms, all ms, last result)."""
    result = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times), times, result


def as_mask(mask, n):
    if mask is None:
        return np.zeros(n, dtype=bool)
    return np.asarray(mask).ravel()[:n].astype(bool)


def poselib_camera(cam):
    return {
        "model": "PINHOLE",
        "width": cam["width"],
        "height": cam["height"],
        "params": [cam["focal"], cam["focal"], cam["cx"], cam["cy"]],
    }


def run_opencv(task, sc, pa, pb, repeats):
    k = np.asarray(sc["camera"]["k"], dtype=float)
    thr = sc["threshold_px"]
    n = pa.shape[0]
    extra = {}
    if task == "five-point":

        def call():
            e, mask = cv2.findEssentialMat(
                pa, pb, k, method=cv2.USAC_MAGSAC, prob=CONFIDENCE, threshold=thr, maxIters=MAX_ITERS
            )
            if e is None or e.shape[0] < 3:
                return None, None, mask
            e = e[:3]
            _, r, t, _ = cv2.recoverPose(e, pa, pb, k, mask=mask.copy())
            return r, t, mask

        ms, times, (r, t, mask) = timed(call, repeats)
        e_ms, _, _ = timed(
            lambda: cv2.findEssentialMat(
                pa, pb, k, method=cv2.USAC_MAGSAC, prob=CONFIDENCE, threshold=thr, maxIters=MAX_ITERS
            ),
            repeats,
        )
        extra["find_essential_only_ms"] = e_ms
        return ms, times, {"R": r, "t": t, "mask": as_mask(mask, n)}, extra
    if task == "eight-point-f":
        ms, times, (f, mask) = timed(
            lambda: cv2.findFundamentalMat(pa, pb, cv2.USAC_FM_8PTS, thr, CONFIDENCE, MAX_ITERS), repeats
        )
        f = None if f is None or f.shape[0] < 3 else f[:3]
        return ms, times, {"F": f, "mask": as_mask(mask, n)}, extra
    if task == "homography":
        ms, times, (h, mask) = timed(
            lambda: cv2.findHomography(
                pa, pb, cv2.USAC_MAGSAC, thr, maxIters=MAX_ITERS, confidence=CONFIDENCE
            ),
            repeats,
        )
        h = None if h is None or h.shape[0] < 3 else h
        return ms, times, {"H": h, "mask": as_mask(mask, n)}, extra
    raise ValueError(task)


def run_poselib(task, sc, pa, pb, repeats, ransac_extra):
    thr = sc["threshold_px"]
    n = pa.shape[0]
    if task == "five-point":
        cam = poselib_camera(sc["camera"])
        opt = {"max_epipolar_error": thr, **ransac_extra}
        ms, times, (pose, info) = timed(
            lambda: poselib.estimate_relative_pose(pa, pb, cam, cam, opt, {}), repeats
        )
        return ms, times, {"R": pose.R, "t": pose.t, "mask": as_mask(info.get("inliers"), n)}, {
            "iterations": info.get("iterations")
        }
    if task == "eight-point-f":
        opt = {"max_epipolar_error": thr, **ransac_extra}
        ms, times, (f, info) = timed(lambda: poselib.estimate_fundamental(pa, pb, opt, {}), repeats)
        return ms, times, {"F": f, "mask": as_mask(info.get("inliers"), n)}, {
            "iterations": info.get("iterations")
        }
    if task == "homography":
        opt = {"max_reproj_error": thr, **ransac_extra}
        ms, times, (h, info) = timed(lambda: poselib.estimate_homography(pa, pb, opt, {}), repeats)
        return ms, times, {"H": h, "mask": as_mask(info.get("inliers"), n)}, {
            "iterations": info.get("iterations")
        }
    raise ValueError(task)


def accuracy(task, sc, est):
    truth = np.asarray(sc["is_inlier"], dtype=bool)
    precision, recall = precision_recall(est["mask"], truth)
    out = {
        "recall": recall,
        "precision": precision,
        "n_inliers": int(np.sum(est["mask"])),
        "rotation_err_deg": None,
        "translation_err_deg": None,
        "sampson_clean_px": None,
        "transfer_clean_px": None,
    }
    ca = np.asarray(sc["clean_a"], dtype=float)[truth]
    cb = np.asarray(sc["clean_b"], dtype=float)[truth]
    if task == "five-point" and est.get("R") is not None:
        out["rotation_err_deg"] = rotation_error_deg(est["R"], sc["rotation"])
        out["translation_err_deg"] = translation_error_deg(est["t"], sc["translation"])
    if task == "eight-point-f" and est.get("F") is not None:
        v = float(np.mean(sampson_px(np.asarray(est["F"]), ca, cb)))
        out["sampson_clean_px"] = v if math.isfinite(v) else None
    if task == "homography" and est.get("H") is not None:
        v = float(np.mean(transfer_px(np.asarray(est["H"]), ca, cb)))
        out["transfer_clean_px"] = v if math.isfinite(v) else None
    return out


# ------------------------------------------------------------------------------------------------
# Runs and tables
# ------------------------------------------------------------------------------------------------


def load_json(path):
    with open(path) as f:
        return json.load(f)


def run_topomap_group(topomap_bin, outdir, task, n, repeats):
    """Times topomap on the scenes of one (task, n) with the anchor_topomap binary; its records."""
    name = f"topomap_{task}_{n}.json"
    subprocess.run(
        [topomap_bin, outdir, "--task", task, "--n", str(n), "--repeats", str(repeats), "--no-extras", "--results", name],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return load_json(os.path.join(outdir, name))["runs"]


def run(outdir, repeats, topomap_bin=None):
    manifest = load_json(os.path.join(outdir, "manifest.json"))
    topo = load_json(os.path.join(outdir, "topomap_results.json"))
    topo_by_key = {(r["task"], r["n"], r["index"]): r for r in topo["runs"]}
    load_start = open("/proc/loadavg").read().strip()
    groups = {}
    for entry in manifest["entries"]:
        groups.setdefault((entry["task"], entry["n"]), []).append(entry)
    records = []
    for g, ((task, n), entries) in enumerate(groups.items()):
        anchored = task in ("five-point", "eight-point-f", "homography")
        # Interleaved: topomap is timed again on this group right before (even groups) or after (odd
        # groups) the anchors, so that both see the same machine load.
        if topomap_bin and g % 2 == 0:
            topo_by_key.update({(r["task"], r["n"], r["index"]): r for r in run_topomap_group(topomap_bin, outdir, task, n, repeats)})
        group_records = []
        for entry in entries:
            index = entry["index"]
            rec = {"task": task, "n": n, "index": index}
            if anchored:
                sc = load_json(os.path.join(outdir, entry["file"]))
                pa = np.ascontiguousarray(np.asarray(sc["pixels_a"], dtype=np.float64))
                pb = np.ascontiguousarray(np.asarray(sc["pixels_b"], dtype=np.float64))
                ms, times, est, extra = run_opencv(task, sc, pa, pb, repeats)
                rec["opencv"] = {"median_ms": ms, "times_ms": times, "accuracy": accuracy(task, sc, est), **extra}
                ms, times, est, extra = run_poselib(task, sc, pa, pb, repeats, {})
                rec["poselib"] = {"median_ms": ms, "times_ms": times, "accuracy": accuracy(task, sc, est), **extra}
                ms, times, est, extra = run_poselib(task, sc, pa, pb, repeats, POSELIB_MATCHED)
                rec["poselib_matched"] = {
                    "median_ms": ms,
                    "times_ms": times,
                    "accuracy": accuracy(task, sc, est),
                    **extra,
                }
            group_records.append(rec)
        if topomap_bin and g % 2 == 1:
            topo_by_key.update({(r["task"], r["n"], r["index"]): r for r in run_topomap_group(topomap_bin, outdir, task, n, repeats)})
        for rec in group_records:
            t = topo_by_key[(task, n, rec["index"])]
            rec["topomap"] = {
                "median_ms": t["median_ms"],
                "accuracy": t["accuracy"],
                "iterations": t["iterations"],
                "oracle_rot": t.get("oracle_rotation_err_deg"),
                "oracle_trans": t.get("oracle_translation_err_deg"),
            }
            if anchored:
                print(
                    f"compare: {task:<14} n={n:<5} #{rec['index']}: topomap {t['median_ms']:8.3f} ms, "
                    f"OpenCV {rec['opencv']['median_ms']:8.3f} ms, PoseLib {rec['poselib']['median_ms']:8.3f} ms, "
                    f"PoseLib matched {rec['poselib_matched']['median_ms']:8.3f} ms",
                    file=sys.stderr,
                )
        records.extend(group_records)
    result = {
        "repeats": repeats,
        "interleaved": bool(topomap_bin),
        "versions": {"opencv": cv2.__version__, "poselib": getattr(poselib, "__version__", "?"), "numpy": np.__version__},
        "loadavg": {
            "topomap_start": topo.get("loadavg_start"),
            "topomap_end": topo.get("loadavg_end"),
            "anchors_start": load_start,
            "anchors_end": open("/proc/loadavg").read().strip(),
        },
        "records": records,
        "solvers": topo.get("solvers", []),
        "attribution": topo.get("attribution", []),
    }
    with open(os.path.join(outdir, "anchor_results.json"), "w") as f:
        json.dump(result, f, indent=1)
    print_tables([result])


def med(values):
    v = [x for x in values if x is not None and math.isfinite(x)]
    return statistics.median(v) if v else None


def mean(values):
    v = [x for x in values if x is not None and math.isfinite(x)]
    return sum(v) / len(v) if v else None


def worst(values, best=max):
    v = [x for x in values if x is not None and math.isfinite(x)]
    return best(v) if v else None


def summarize(results):
    """Per (task, n, lib): median over runs of (median over scenes) times and accuracies."""
    keys = []
    for r in results:
        for rec in r["records"]:
            if (rec["task"], rec["n"]) not in keys:
                keys.append((rec["task"], rec["n"]))
    out = {}
    for key in keys:
        for lib in LIBS:
            per_run = []
            for r in results:
                recs = [x for x in r["records"] if (x["task"], x["n"]) == key and lib in x]
                if not recs:
                    continue
                accs = [x[lib]["accuracy"] or {} for x in recs]
                per_run.append(
                    {
                        "ms": med(x[lib]["median_ms"] for x in recs),
                        "ms_e_only": med(x[lib].get("find_essential_only_ms") for x in recs),
                        "rot": med(a.get("rotation_err_deg") for a in accs),
                        "rot_max": worst(a.get("rotation_err_deg") for a in accs),
                        "trans": med(a.get("translation_err_deg") for a in accs),
                        "trans_max": worst(a.get("translation_err_deg") for a in accs),
                        "recall": mean(a.get("recall") for a in accs),
                        "recall_min": worst((a.get("recall") for a in accs), best=min),
                        "precision": mean(a.get("precision") for a in accs),
                        "model_px": med(a.get("sampson_clean_px") or a.get("transfer_clean_px") for a in accs),
                        "oracle_rot": med(x[lib].get("oracle_rot") for x in recs),
                        "oracle_trans": med(x[lib].get("oracle_trans") for x in recs),
                        "scenes": len(recs),
                        "failed": sum(1 for a in accs if not a),
                    }
                )
            if per_run:
                out[(key, lib)] = {
                    k: (
                        med(p[k] for p in per_run)
                        if k not in ("scenes", "failed")
                        else max(p[k] for p in per_run)
                    )
                    for k in per_run[0]
                }
                out[(key, lib)]["runs_ms"] = [p["ms"] for p in per_run]
    return keys, out


def fmt(x, digits=3):
    if x is None:
        return "–"
    return f"{x:.{digits}f}"


def print_tables(results):
    keys, s = summarize(results)
    runs = len(results)
    print()
    print(f"Verifiers: median over scenes of the per-scene median time (ms){', median over %d runs' % runs if runs > 1 else ''}.")
    print("Ratios are topomap / anchor (< 1: topomap faster). Accuracy cells: topomap / OpenCV / PoseLib (defaults).")
    print()
    print(
        "| task | N | topomap ms | OpenCV ms | PoseLib ms | PoseLib matched-stop ms | topomap/OpenCV | topomap/PoseLib "
        "| topomap/PoseLib matched | rot err ° (median) | trans err ° (median) | recall (mean) | model err px (median) |"
    )
    print("|" + "---|" * 13)
    for key in keys:
        t = s.get((key, "topomap"))
        cv = s.get((key, "opencv"))
        pl = s.get((key, "poselib"))
        plm = s.get((key, "poselib_matched"))

        def g(d, k, digits=3):
            return fmt(d[k], digits) if d else "–"

        def ratio(d):
            return fmt(t["ms"] / d["ms"], 2) if d and t and d["ms"] else "–"

        def triple(k, digits):
            return " / ".join(g(d, k, digits) for d in (t, cv, pl))

        print(
            f"| {key[0]} | {key[1]} | {g(t, 'ms')} | {g(cv, 'ms')} | {g(pl, 'ms')} | {g(plm, 'ms')} "
            f"| {ratio(cv)} | {ratio(pl)} | {ratio(plm)} | {triple('rot', 4)} | {triple('trans', 4)} "
            f"| {triple('recall', 3)} | {triple('model_px', 3)} |"
        )
    print()
    # Planar speed-up.
    for n in sorted({k[1] for k in keys}):
        p = s.get((("planar", n), "topomap"))
        f = s.get((("five-point-panoramic", n), "topomap"))
        if p and f and p["ms"]:
            print(
                f"Planar speed-up on the same PanoramicPlanarMotion scenes, N={n}: five-point {f['ms']:.3f} ms / "
                f"planar {p['ms']:.3f} ms = {f['ms'] / p['ms']:.2f}x (target >= 5x: {'met' if f['ms'] / p['ms'] >= 5 else 'MISSED'})"
            )
    # Attribution: degeneracy tests off.
    att = {}
    for r in results:
        for a in r.get("attribution", []):
            att.setdefault((a["task"], a["n"]), []).append(a)
    if att:
        print()
        print("Attribution (not a benchmark result): topomap verifiers with the degeneracy tests (pure rotation, planar")
        print("scene) switched off, first scenes of each task, median ms.")
        print()
        print("| task | N | default ms | degeneracy tests off ms | share of the tests |")
        print("|---|---|---|---|---|")
        for (task, n), v in att.items():
            d = med(a["default_ms"] for a in v)
            o = med(a["no_degeneracy_test_ms"] for a in v)
            share = fmt(1.0 - o / d, 2) if d and o is not None else "–"
            print(f"| {task} | {n} | {fmt(d)} | {fmt(o)} | {share} |")
        for n in sorted({k[1] for k in att}):
            p = att.get(("planar", n))
            f = att.get(("five-point-panoramic", n))
            if p and f:
                po = med(a["no_degeneracy_test_ms"] for a in p)
                fo = med(a["no_degeneracy_test_ms"] for a in f)
                if po and fo:
                    print(f"\nWithout the degeneracy tests, N={n}: five-point / planar = {fo / po:.2f}x")
    # Extra details.
    print()
    print("Details per library (PoseLib matched-stop included): worst scene over the runs, mean precision.")
    print()
    print("| task | N | lib | scenes | failed | rot err ° max | trans err ° max | recall min | precision mean | OpenCV findEssentialMat only ms |")
    print("|" + "---|" * 10)
    for key in keys:
        for lib in LIBS:
            d = s.get((key, lib))
            if not d:
                continue
            print(
                f"| {key[0]} | {key[1]} | {lib} | {d['scenes']} | {d['failed']} | {fmt(d['rot_max'], 4)} | "
                f"{fmt(d['trans_max'], 4)} | {fmt(d['recall_min'])} | {fmt(d['precision'])} | {fmt(d['ms_e_only'])} |"
            )
    # Minimal solvers.
    print()
    print("Minimal solvers (anchor_topomap in-binary timing, median over runs): µs per solve.")
    print()
    print("| solver | µs/solve | target |")
    print("|---|---|---|")
    names = []
    for r in results:
        for x in r.get("solvers", []):
            if x["solver"] not in names:
                names.append(x["solver"])
    for name in names:
        v = med(x["us_per_solve"] for r in results for x in r.get("solvers", []) if x["solver"] == name)
        target = TARGET_SOLVER_US.get(name)
        verdict = "–" if target is None else (f"≤ {target} ({'met' if v <= target else 'MISSED'})")
        print(f"| {name} | {fmt(v)} | {verdict} |")
    # Targets.
    print()
    print("Targets:")
    for n in sorted({k[1] for k in keys}):
        t = s.get((("five-point", n), "topomap"))
        cv = s.get((("five-point", n), "opencv"))
        pl = s.get((("five-point", n), "poselib"))
        if t and cv and pl:
            checks = [
                ("5-pt time <= OpenCV USAC_MAGSAC", t["ms"] <= cv["ms"]),
                ("5-pt time <= 0.75x PoseLib", t["ms"] <= 0.75 * pl["ms"]),
                (f"rot err <= {TARGET_ROT_DEG[n]}°", (t["rot"] or 1e9) <= TARGET_ROT_DEG[n]),
                (f"trans err <= {TARGET_TRANS_DEG[n]}°", (t["trans"] or 1e9) <= TARGET_TRANS_DEG[n]),
                ("recall >= 0.95", (t["recall"] or 0) >= 0.95),
            ]
            print(f"  N={n}: " + "; ".join(f"{c}: {'met' if ok else 'MISSED'}" for c, ok in checks))
            if t.get("oracle_rot") is not None:
                print(
                    f"  N={n}: oracle reference (LM from the true pose on exactly the true inliers, median): "
                    f"rot {t['oracle_rot']:.4f}°, trans {t['oracle_trans']:.4f}°; topomap {fmt(t['rot'], 4)}° / {fmt(t['trans'], 4)}°, "
                    f"OpenCV {fmt(cv['rot'], 4)}° / {fmt(cv['trans'], 4)}°, PoseLib {fmt(pl['rot'], 4)}° / {fmt(pl['trans'], 4)}°"
                )
        for task, label in (("eight-point-f", "8-pt F time <= OpenCV USAC_FM_8PTS"), ("homography", "H time <= OpenCV USAC_MAGSAC")):
            t = s.get(((task, n), "topomap"))
            cv = s.get(((task, n), "opencv"))
            if t and cv:
                acc = ""
                if t["model_px"] is not None and cv["model_px"] is not None:
                    acc = f" (clean-point error topomap {t['model_px']:.3f} px vs OpenCV {cv['model_px']:.3f} px)"
                print(f"  N={n}: {label}: {'met' if t['ms'] <= cv['ms'] else 'MISSED'}{acc}")
    loads = [r.get("loadavg", {}) for r in results]
    print()
    for i, l in enumerate(loads):
        print(f"Load average run {i + 1}: {l}")
    if results:
        print(f"Versions: {results[0].get('versions')}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("outdir")
    r.add_argument("--repeats", type=int, default=9)
    r.add_argument(
        "--topomap-bin",
        help="anchor_topomap binary: re-time topomap per (task, N) group next to the anchors (interleaved)",
    )
    s = sub.add_parser("summary")
    s.add_argument("outdirs", nargs="+")
    args = ap.parse_args()
    if args.cmd == "run":
        run(args.outdir, max(1, args.repeats), args.topomap_bin)
    else:
        print_tables([load_json(os.path.join(d, "anchor_results.json")) for d in args.outdirs])


if __name__ == "__main__":
    main()
