#!/usr/bin/env bash
# The libFuzzer harnesses (tests/fuzz: request conversion, image header/decode, polygons,
# model/view blobs, configuration file), built with clang-14 + ASan + UBSan in their own build
# directory (only the fuzz targets and what they need), then run:
#   scripts/fuzz.sh                  each harness for REACQ_FUZZ_SECONDS (5) on its seeds: ctest -L fuzz
#   scripts/fuzz.sh --runs N         each harness until N executions (the long run: 1000000)
#   scripts/fuzz.sh --seeds          rewrite the seed corpora (reacq-make-fuzz-seeds; checked in)
# scripts/test.sh runs the first (REACQ_FUZZ=0 skips it).
# A crash leaves crash-* in the working directory: add it to tests/fuzz/corpus/<harness>/ as a
# regression input once fixed.
set -euo pipefail
cd "$(dirname "$0")/.."
export CCACHE_BASEDIR="$PWD"
BUILD_DIR=${REACQ_FUZZ_BUILD_DIR:-build-fuzz}
JOBS=${REACQ_JOBS:-$(nproc)}
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -gline-tables-only" \
  -DCMAKE_CXX_COMPILER=clang++-14 -DREACQ_FUZZ=ON -DREACQ_BUILD_TESTS=OFF \
  -DREACQ_FUZZ_SECONDS="${REACQ_FUZZ_SECONDS:-5}" >/dev/null
if [ "${1:-}" = "--seeds" ]; then
  cmake --build "$BUILD_DIR" -j "$JOBS" --target reacq-make-fuzz-seeds
  exec "$BUILD_DIR/tests/fuzz/reacq-make-fuzz-seeds" . tests/fuzz/corpus
fi
cmake --build "$BUILD_DIR" -j "$JOBS" --target fuzz_all
if [ "${1:-}" = "--runs" ]; then
  RUNS=${2:?--runs needs a number}
  for h in request image polygon model config; do
    work="$BUILD_DIR/tests/fuzz/work/$h"
    mkdir -p "$work"
    echo "== fuzz_$h: $RUNS runs"
    "$BUILD_DIR/tests/fuzz/fuzz_$h" -runs="$RUNS" -timeout=10 -rss_limit_mb=2048 \
      -print_final_stats=1 "$work" "tests/fuzz/corpus/$h" 2>&1 | grep -E "stat::number_of_executed_units|stat::new_units_added|Done|ERROR|SUMMARY" || true
  done
else
  ctest --test-dir "$BUILD_DIR" -L fuzz --output-on-failure
fi
