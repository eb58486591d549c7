#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (build-fuzz/) and runs each for SECONDS (default 30)
# on a copy of its committed seed corpus; any crash, leak or sanitizer report fails the run and
# leaves the reproducer in build-fuzz/artifacts/. Usage: fuzz/run.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-30}"
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
  -DFORCEFIELD_BUILD_FUZZERS=ON -DFORCEFIELD_BUILD_TESTS=OFF -DFORCEFIELD_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build build-fuzz --target forcefield_fuzzers
mkdir -p build-fuzz/artifacts
for name in frame_message control_message realtime_segment; do
  work="build-fuzz/corpus/$name"
  rm -rf "$work" && mkdir -p "$work" && cp fuzz/corpus/$name/* "$work/"
  echo "fuzz: $name for ${seconds} s"
  ./build-fuzz/fuzz/fuzz_$name -max_total_time="$seconds" -max_len=70000 -rss_limit_mb=1024 \
    -artifact_prefix=build-fuzz/artifacts/$name- "$work" fuzz/corpus/$name 2>&1 | tail -n 3
done
