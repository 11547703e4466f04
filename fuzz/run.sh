#!/usr/bin/env bash
# Coverage-guided fuzzing on the stable toolchain (no cargo-fuzz / nightly needed): builds the
# targets with sanitizer-coverage instrumentation and runs libFuzzer on one of them.
#   fuzz/run.sh verify_arbitrary 300     # target, seconds (MAX_LEN=131072 for the map_open target: its seed map is 72 KB)
set -euo pipefail
cd "$(dirname "$0")"
target=${1:-verify_arbitrary}
seconds=${2:-120}
triple=$(rustc -vV | sed -n 's/^host: //p')
RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Cdebug-assertions -Coverflow-checks" \
    cargo build --release --target "$triple" --target-dir target/cov --bin "$target"
cargo run --release -q --bin make_seeds   # valid seeds for the loader targets
mkdir -p "corpus/$target"
"./target/cov/$triple/release/$target" "corpus/$target" -max_total_time="$seconds" -max_len="${MAX_LEN:-4096}" \
    -rss_limit_mb=4096
