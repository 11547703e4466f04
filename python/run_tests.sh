#!/usr/bin/env bash
# Builds the topomap wheel in a fresh virtualenv (target/python-venv), installs it and runs the
# Python tests (python/tests). The README's Python test command; `.ci/run` runs it. Needs python3
# with venv and the Rust toolchain; maturin, numpy, pytest and OpenCV (for the side-by-side test)
# come from PyPI, and networkx and matplotlib for Map.to_networkx and the plotting example. The map tests use the command-line tool.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/python-venv
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/pip" install -q --upgrade pip
"$venv/bin/pip" install -q "maturin>=1.9,<2" "numpy>=1.21" "pytest>=7" opencv-python-headless \
    networkx matplotlib
# The command-line tool the map tests compare with: the one given in TOPOMAP_BIN (CI passes the one
# `cargo test --workspace --release` just built), else built here.
if [ -z "${TOPOMAP_BIN:-}" ]; then
    cargo build --release -p topomap-cli
    export TOPOMAP_BIN="$PWD/target/release/topomap"
fi
rm -rf target/wheels
"$venv/bin/maturin" build --release --manifest-path python/Cargo.toml --out target/wheels
"$venv/bin/pip" install -q target/wheels/topomap-*.whl
cd python/tests
status=0
../../"$venv"/bin/python -m pytest -q -p no:cacheprovider . || status=$?
if [ "$status" -eq 5 ]; then
    echo "pytest collected no tests: the Python tests must run" >&2
fi
exit "$status"
