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
[ ! -e "$work/demo/volumes" ] || { echo "demo wrote volumes without --volumes"; exit 1; }
for merge in average minimum exp; do
  "$ff" fuse --dataset "$work/demo/dataset" --out "$work/$merge" --resolution 64 --merge "$merge" \
    --truncation-m 0.1 --exp-n 2 > "$work/fuse.log"
  grep -q "frames/s" "$work/fuse.log"
  python3 "$(dirname "$0")/check_volume.py" "$work/$merge"
done
grep -q '"exp_n": 2.0' "$work/exp/volume.json"

# query: forces at control points of the fused volume, GPU and CPU reference agree on status.
printf 'x,y,z\n0.1,0.1,0.06\n0.0,0.0,0.16\n0.0,0.06,0.05\n9,9,9\n' > "$work/points.csv"
"$ff" query --volume "$work/exp" --points "$work/points.csv" --out "$work/forces.csv" --wrench-out "$work/wrench.csv"
head -1 "$work/forces.csv" | grep -qx "x,y,z,fx,fy,fz,d,gx,gy,gz,observed_fraction,filled,status"
[ "$(wc -l < "$work/forces.csv")" -eq 5 ]
grep -q ",outside_volume$" "$work/forces.csv"
grep -q "^fx,fy,fz,tx,ty,tz,n_cp,scale$" "$work/wrench.csv"
"$ff" query --volume "$work/exp" --points "$work/points.csv" --backend device --out "$work/forces_device.csv"
diff <(cut -d, -f13 "$work/forces.csv") <(head -5 "$work/forces_device.csv" | cut -d, -f13)
"$ff" query --volume "$work/exp" --points "$work/points.csv" --cpu > "$work/forces_cpu.csv"
diff <(cut -d, -f13 "$work/forces.csv") <(head -5 "$work/forces_cpu.csv" | cut -d, -f13)
tail -1 "$work/forces_cpu.csv" | grep -q "^# wrench_R"

expect_error() {  # expect_error <pattern> <args...>
  local pattern="$1"
  shift
  if "$ff" "$@" > "$work/err.log" 2>&1; then
    echo "expected failure: $*"
    exit 1
  fi
  grep -q -- "$pattern" "$work/err.log" || { echo "missing '$pattern' in:"; cat "$work/err.log"; exit 1; }
}
expect_error "unknown merge scheme" fuse --dataset "$work/demo/dataset" --out "$work/x" --merge median
expect_error "truncation distance" fuse --dataset "$work/demo/dataset" --out "$work/x" --truncation-m 0.001
expect_error "camera.json" fuse --dataset "$work/nonexistent" --out "$work/x"
expect_error "unknown option --bogus" fuse --bogus 1
expect_error "--exp-n" fuse --dataset "$work/demo/dataset" --out "$work/x" --merge exp --exp-n -1
expect_error "device limit" fuse --dataset "$work/demo/dataset" --out "$work/x" --resolution 4096
expect_error "unknown command" frobnicate
printf 'x,y,z\n1,2\n' > "$work/bad_points.csv"
expect_error "bad_points.csv, line 2" query --volume "$work/exp" --points "$work/bad_points.csv"
expect_error "--n: " query --volume "$work/exp" --points "$work/points.csv" --n 4
expect_error "unknown fill rule" query --volume "$work/exp" --points "$work/points.csv" --fill magic
echo "cli: all checks passed"
