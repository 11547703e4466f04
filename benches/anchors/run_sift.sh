#!/usr/bin/env bash
# SIFT quality and speed side by side with OpenCV (see sift_compare.py and benches/README.md).
# Usage: benches/anchors/run_sift.sh [OUTDIR]    Environment: REPEATS (default 7)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="${1:-$here/out/sift}"
venv="$here/.venv"
OPENCV_VERSION="5.0.0.93"
NUMPY_VERSION="2.4.6"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
[[ -x "$venv/bin/python" ]] || python3 -m venv "$venv"
"$venv/bin/python" -c "import cv2, numpy" 2>/dev/null ||
    "$venv/bin/pip" install --quiet "opencv-python-headless==$OPENCV_VERSION" "numpy==$NUMPY_VERSION"
(cd "$root" && cargo build --release -q -p topomap-benches --bin anchor_sift)
"$venv/bin/python" "$here/sift_compare.py" "$out"
