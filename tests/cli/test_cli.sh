#!/usr/bin/env bash
# End-to-end through the command line: demo writes a dataset, fuse reads it back, NumPy loads
# the result; bad input gives a typed error and a non-zero exit status.
set -euo pipefail
ff="$1"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

"$ff" devices | grep -q "suitable: yes"
"$ff" demo --frames 4 --resolution 64 --out "$work/demo" > "$work/demo.log"
grep -q "^exp " "$work/demo.log"
for merge in average minimum exp; do
  "$ff" fuse --dataset "$work/demo/dataset" --out "$work/$merge" --resolution 64 --merge "$merge" \
    --truncation-m 0.1 --exp-n 2 > "$work/fuse.log"
  grep -q "frames/s" "$work/fuse.log"
  python3 "$(dirname "$0")/check_volume.py" "$work/$merge"
done
grep -q '"exp_n": 2.0' "$work/exp/volume.json"

expect_error() {  # expect_error <pattern> <args...>
  local pattern="$1"
  shift
  if "$ff" "$@" > "$work/err.log" 2>&1; then
    echo "expected failure: $*"
    exit 1
  fi
  grep -q "$pattern" "$work/err.log" || { echo "missing '$pattern' in:"; cat "$work/err.log"; exit 1; }
}
expect_error "unknown merge scheme" fuse --dataset "$work/demo/dataset" --out "$work/x" --merge median
expect_error "truncation distance" fuse --dataset "$work/demo/dataset" --out "$work/x" --truncation-m 0.001
expect_error "camera.json" fuse --dataset "$work/nonexistent" --out "$work/x"
expect_error "unknown option --bogus" fuse --bogus 1
expect_error "exp merge parameter n" fuse --dataset "$work/demo/dataset" --out "$work/x" --merge exp --exp-n -1
expect_error "device limit" fuse --dataset "$work/demo/dataset" --out "$work/x" --resolution 4096
expect_error "unknown command" frobnicate
echo "cli: all checks passed"
