#!/usr/bin/env python3
"""Side-by-side: topomap-brute `BruteForce::knn2` vs faiss `IndexFlatL2` (k=2), one thread each.

Anchor versions (PyPI, installed in benches/anchors/.venv):
    faiss-cpu 1.16.1, numpy 2.4.6

What it does
  1. Generates random u8 128-d descriptors with numpy (`default_rng(seed)`), n queries and n train
     descriptors for n in SIZES, and writes them raw (`q{n}.u8`, `t{n}.u8`, n*128 bytes) to OUT.
  2. faiss, one OpenMP thread: `IndexFlatL2(128)`; times `search(q, 2)` on the float32 copies
     (median of REPEATS calls after one warm-up; the train set is added once, outside the timing),
     and also `add + search` including the u8 -> float32 conversion of both sets (the work our
     `knn2` call does from bytes). Checks that faiss's nearest-neighbour distances equal the exact
     integer distances computed by numpy.
  3. Ours: the `brute` criterion bench of topomap-benches (built once with `cargo bench --no-run`,
     or `--bench-bin PATH`), run with TOPOMAP_BRUTE_DATA=OUT,
     TOPOMAP_BRUTE_SKIP_CRITERION=1 and RAYON_NUM_THREADS=1; the bench prints the median of
     REPEATS `knn2` calls (bytes in, `Vec<Neighbors2>` out, train preparation included) and the
     single-core faer SGEMM rate (1024^3, Par::Seq) as `BRUTE_RESULT` lines; both the default
     kernel (AVX-512 VNNI integer on this machine) and the forced f32/faer path are reported.
  Steps 2-3 are repeated RUNS times (interleaved); the table shows the median over runs.

Usage: benches/anchors/.venv/bin/python benches/anchors/brute_faiss.py [--out DIR] [--runs 3]
       [--repeats 15] [--seed 2024]
"""
import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import faiss  # noqa: E402

SIZES = (1000, 2000)
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent


def median_secs(f, repeats):
    f()
    ts = []
    for _ in range(repeats):
        s = time.perf_counter()
        f()
        ts.append(time.perf_counter() - s)
    return float(np.median(ts))


def write_data(out, seed):
    rng = np.random.default_rng(seed)
    data = {}
    for n in SIZES:
        q = rng.integers(0, 256, size=(n, 128), dtype=np.uint8)
        t = rng.integers(0, 256, size=(n, 128), dtype=np.uint8)
        (out / f"q{n}.u8").write_bytes(q.tobytes())
        (out / f"t{n}.u8").write_bytes(t.tobytes())
        data[n] = (q, t)
    return data


def check_faiss(q, t, dist):
    """faiss's nearest distances vs exact integer distances (numpy, int64)."""
    qi, ti = q.astype(np.int64), t.astype(np.int64)
    d2 = (qi * qi).sum(1)[:, None] + (ti * ti).sum(1)[None, :] - 2 * qi @ ti.T
    part = np.sort(d2, axis=1)[:, :2]
    return int(np.abs(part - dist.astype(np.int64)).max())


def run_faiss(data, repeats):
    faiss.omp_set_num_threads(1)
    res = {}
    for n, (q, t) in data.items():
        qf, tf = q.astype(np.float32), t.astype(np.float32)
        index = faiss.IndexFlatL2(128)
        index.add(tf)
        search = median_secs(lambda: index.search(qf, 2), repeats)

        def full():
            ix = faiss.IndexFlatL2(128)
            ix.add(t.astype(np.float32))
            ix.search(q.astype(np.float32), 2)

        total = median_secs(full, repeats)
        dist, _ = index.search(qf, 2)
        res[n] = (search, total, check_faiss(q, t, dist))
    return res


def build_bench():
    """Builds the criterion bench once; returns the path of its executable."""
    cmd = ["cargo", "bench", "--no-run", "-p", "topomap-benches", "--bench", "brute"]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    m = re.search(r"Executable .*brute\.rs \(([^)]+)\)", p.stderr)
    if p.returncode != 0 or not m:
        sys.exit(f"cargo bench --no-run failed:\n{p.stderr[-3000:]}")
    return ROOT / m.group(1)


def run_ours(binary, out, repeats):
    env = dict(os.environ)
    env.update(
        TOPOMAP_BRUTE_DATA=str(out),
        TOPOMAP_BRUTE_SKIP_CRITERION="1",
        RAYON_NUM_THREADS="1",
        BRUTE_REPEATS=str(repeats),
    )
    p = subprocess.run([str(binary), "--bench"], cwd=ROOT, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{binary} failed:\n{p.stderr[-3000:]}")
    peak, ours = None, {}
    for line in p.stdout.splitlines():
        if not line.startswith("BRUTE_RESULT"):
            continue
        kv = dict(re.findall(r"(\w+)=([\w.]+)", line))
        if kv["kind"] == "sgemm":
            peak = float(kv["gflops"])
        elif kv["kind"] in ("knn2", "knn2_f32") and kv["threads"] == "1":
            ours.setdefault((kv["kind"], int(kv["n"])), float(kv["median_ms"]) / 1e3)
    return peak, ours


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "out" / "brute")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--bench-bin", type=Path, help="prebuilt bench executable (default: build it)")
    a = ap.parse_args()
    binary = a.bench_bin or build_bench()
    a.out.mkdir(parents=True, exist_ok=True)
    data = write_data(a.out, a.seed)
    print(f"faiss {faiss.__version__}, numpy {np.__version__}; data in {a.out}")
    runs = []
    for r in range(a.runs):
        f = run_faiss(data, a.repeats)
        peak, ours = run_ours(binary, a.out, a.repeats)
        runs.append((f, peak, ours))
        for n in SIZES:
            print(
                f"run {r + 1}: n={n} ours {ours['knn2', n] * 1e3:.3f} ms"
                f" (f32 path {ours['knn2_f32', n] * 1e3:.3f} ms), faiss search {f[n][0] * 1e3:.3f} ms"
                f" (add+search {f[n][1] * 1e3:.3f} ms, max |d - exact| = {f[n][2]}),"
                f" sgemm {peak:.1f} GFLOP/s"
            )
    med = lambda xs: float(np.median(xs))  # noqa: E731
    peak = med([p for _, p, _ in runs])
    print()
    print(f"medians over {a.runs} runs x {a.repeats} repeats, one thread each")
    print(
        "| size | ours 1-thr ms | faiss search 1-thr ms | faiss add+search ms "
        "| ours/faiss | SGEMM peak GFLOP/s | ours GFLOP/s | ours % of peak | ours f32 path ms "
        "| f32 path % of peak |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in SIZES:
        o = med([ours["knn2", n] for _, _, ours in runs])
        o32 = med([ours["knn2_f32", n] for _, _, ours in runs])
        g32 = 2 * n * n * 128 / o32 / 1e9
        fs = med([f[n][0] for f, _, _ in runs])
        ft = med([f[n][1] for f, _, _ in runs])
        g = 2 * n * n * 128 / o / 1e9
        print(
            f"| {n}x{n}x128 | {o * 1e3:.3f} | {fs * 1e3:.3f} | {ft * 1e3:.3f} | {o / fs:.2f} "
            f"| {peak:.1f} | {g:.1f} | {100 * g / peak:.0f} % | {o32 * 1e3:.3f} | {100 * g32 / peak:.0f} % |"
        )


if __name__ == "__main__":
    main()
