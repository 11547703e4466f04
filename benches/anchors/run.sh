#!/usr/bin/env bash
# Side-by-side comparison of topomap's verifiers with OpenCV (USAC) and PoseLib on the same
# exported synthetic scenes. See benches/README.md.
#
# Usage: benches/anchors/run.sh [OUTDIR]
#   OUTDIR   default benches/anchors/out; each run writes OUTDIR/run<k>/
# Environment:
#   RUNS     number of full runs (export, topomap, anchors), default 2; the summary is the median
#   SCENES   scenes per task and size, default 12
#   REPEATS  timed repeats per scene and library, default 7
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="${1:-$here/out}"
runs="${RUNS:-2}"
scenes="${SCENES:-12}"
repeats="${REPEATS:-7}"
venv="$here/.venv"

# Pinned anchor versions (PyPI).
OPENCV_VERSION="5.0.0.93"
POSELIB_VERSION="2.0.5"
NUMPY_VERSION="2.4.6"

export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1

if [[ ! -x "$venv/bin/python" ]]; then
    python3 -m venv "$venv"
fi
if ! "$venv/bin/python" - <<PY 2>/dev/null
import cv2, poselib, numpy, sys
from importlib.metadata import version
ok = (version("opencv-python-headless") == "$OPENCV_VERSION" and version("poselib") == "$POSELIB_VERSION"
      and version("numpy") == "$NUMPY_VERSION")
sys.exit(0 if ok else 1)
PY
then
    "$venv/bin/pip" install --quiet --disable-pip-version-check \
        "opencv-python-headless==$OPENCV_VERSION" "poselib==$POSELIB_VERSION" "numpy==$NUMPY_VERSION"
fi

cd "$root"
cargo build --release -p topomap-benches --bin anchor_export --bin anchor_topomap

dirs=()
for k in $(seq 1 "$runs"); do
    d="$out/run$k"
    rm -rf "$d"
    mkdir -p "$d"
    echo "== run $k/$runs: $d (load: $(cut -d' ' -f1-3 /proc/loadavg))" >&2
    cargo run --quiet --release -p topomap-benches --bin anchor_export -- "$d" --scenes "$scenes"
    cargo run --quiet --release -p topomap-benches --bin anchor_topomap -- "$d" --repeats "$repeats"
    "$venv/bin/python" "$here/compare.py" run "$d" --repeats "$repeats" \
        --topomap-bin "${CARGO_TARGET_DIR:-$root/target}/release/anchor_topomap" > "$d/table.md"
    dirs+=("$d")
done

echo "== summary over $runs run(s)" >&2
"$venv/bin/python" "$here/compare.py" summary "${dirs[@]}" | tee "$out/summary.md"
