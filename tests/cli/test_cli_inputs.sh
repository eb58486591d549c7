#!/usr/bin/env bash
# Input files through the command line (docs/datasets.md): every bad file is refused with an exit
# status in 1..127 and a message naming the file (and line, or the option), and a refused run
# leaves an existing output folder byte-identical.
set -euo pipefail
ff="$1"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# A tiny noise-free dataset: 64x48 camera, 3 views of a sphere on a plane.
cat > "$work/scene.json" <<'EOF'
{
  "solids": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]},
             {"type": "sphere", "center": [0, 0, 0.1], "radius": 0.1}],
  "camera": {"width": 64, "height": 48, "fx": 50, "fy": 50, "cx": 31.5, "cy": 23.5,
             "min_depth_m": 0.1, "max_depth_m": 3.0},
  "trajectory": {"type": "orbit", "center": [0, 0, 0], "radius_m": 0.8, "height_m": 0.5,
                 "start_deg": 0, "end_deg": 60, "frames": 3},
  "noise": {"model": "none"}
}
EOF
"$ff" render --scene "$work/scene.json" --out "$work/data" > /dev/null
fuse_small() { "$ff" fuse --resolution 32 --size-m 0.8 --min-corner-m -0.4,-0.4,-0.1 "$@"; }
fuse_small --dataset "$work/data" --out "$work/vol" > /dev/null

# expect_error <pattern> <args...>: fails with 0 < status < 128 and the pattern in the output.
expect_error() {
  local pattern="$1" status=0
  shift
  "$ff" "$@" > "$work/err.log" 2>&1 || status=$?
  if [ "$status" -eq 0 ] || [ "$status" -ge 128 ]; then
    echo "expected a failure with status 1..127, got $status: $*"
    cat "$work/err.log"
    exit 1
  fi
  grep -qF -- "$pattern" "$work/err.log" || { echo "missing '$pattern' in:"; cat "$work/err.log"; exit 1; }
}
# expect_error_without <absent> <pattern> <args...>: as expect_error, and <absent> is not in the output.
expect_error_without() {
  local absent="$1"
  shift
  expect_error "$@"
  if grep -qF -- "$absent" "$work/err.log"; then
    echo "unexpected '$absent' in:"
    cat "$work/err.log"
    exit 1
  fi
}
query() { "$ff" query --volume "$work/vol" "$@"; }

# --- control points ---------------------------------------------------------------------------
: > "$work/empty.csv"
expect_error "$work/empty.csv: no control points" query --volume "$work/vol" --points "$work/empty.csv"
printf 'x,y,z\r\n' > "$work/header.csv"
expect_error "$work/header.csv: no control points: the file has only a header" query --volume "$work/vol" --points "$work/header.csv"
mkdir "$work/folder.csv"
expect_error "$work/folder.csv: is a directory" query --volume "$work/vol" --points "$work/folder.csv"
expect_error "$work/absent.csv: file not found" query --volume "$work/vol" --points "$work/absent.csv"
printf '0.1,,0.1\n0,0,0\n' > "$work/empty_field.csv"
expect_error "$work/empty_field.csv, line 1: y (field 2) is empty" query --volume "$work/vol" --points "$work/empty_field.csv"
printf 'x,y,z\n0,0,nan\n' > "$work/nan.csv"
expect_error "$work/nan.csv, line 2: z 'nan' is not finite" query --volume "$work/vol" --points "$work/nan.csv"
printf 'x,y,z\n0,0,0.1m\n' > "$work/unit.csv"
expect_error "$work/unit.csv, line 2: z '0.1m' has 'm' after the number" query --volume "$work/vol" --points "$work/unit.csv"
{ echo "x,y,z"; for i in $(seq 1 1025); do echo "0,0,$i"; done; } > "$work/many.csv"
expect_error "$work/many.csv, line 1026: more than 1024 control points" query --volume "$work/vol" --points "$work/many.csv"
# A byte-order mark is skipped and the first row (no header) is kept: one result line.
printf '\xef\xbb\xbf0.05,0.05,0.3\n' > "$work/bom.csv"
query --points "$work/bom.csv" --out "$work/bom_forces.csv"
[ "$(grep -vc '^#' "$work/bom_forces.csv")" -eq 2 ] || {
  echo "bom.csv: expected the header and 1 row"
  cat "$work/bom_forces.csv"
  exit 1
}
grep -q '^0.05,0.05,0.3' "$work/bom_forces.csv"

# --- datasets: every refusal leaves the existing volume folder byte-identical -------------------
snapshot() { (cd "$work/vol" && find . -type f -print0 | sort -z | xargs -0 sha256sum); }
before=$(snapshot)
fuse_refused() {  # fuse_refused <pattern> <dataset> [more args]: refused, $work/vol unchanged
  local pattern="$1" dataset="$2"
  shift 2
  expect_error "$pattern" fuse --resolution 32 --dataset "$dataset" --out "$work/vol" "$@"
  [ "$(snapshot)" = "$before" ] || { echo "output folder changed by a refused fuse: $dataset"; exit 1; }
}
copy() { rm -rf "$work/$1"; cp -r "$work/data" "$work/$1"; }

copy abs
first_png=$(awk '!/^#/ {print $2; exit}' "$work/abs/depth.txt")
mv "$work/abs/$first_png" "$work/outside.png"
sed -i "0,\|$first_png|s|$first_png|$work/outside.png|" "$work/abs/depth.txt"
line=$(grep -n "$work/outside.png" "$work/abs/depth.txt" | cut -d: -f1)
fuse_refused "$work/abs/depth.txt, line $line: depth image path '$work/outside.png' is absolute" "$work/abs"
fuse_small --dataset "$work/abs" --out "$work/abs_vol" --allow-outside-paths > /dev/null

copy dotdot
sed -i "0,\|$first_png|s|$first_png|../outside.png|" "$work/dotdot/depth.txt"
fuse_refused "$work/dotdot/depth.txt, line $line: depth image path '../outside.png' leads outside" "$work/dotdot"

copy spaces
mv "$work/spaces/$first_png" "$work/spaces/depth/first frame.png"
sed -i "0,\|$first_png|s|$first_png|depth/first frame.png|" "$work/spaces/depth.txt"
fuse_small --dataset "$work/spaces" --out "$work/spaces_vol" > "$work/spaces.log"
cmp "$work/spaces_vol/tsdf.npy" "$work/vol/tsdf.npy"  # the same frames, so the same volume

copy quat
gt_line=$(grep -n -v '^#' "$work/quat/groundtruth.txt" | head -1 | cut -d: -f1)
# Scale the quaternion by 1.01: norm 1.01, beyond the tolerance whatever its components are.
awk -v n="$gt_line" 'NR == n {$5 *= 1.01; $6 *= 1.01; $7 *= 1.01; $8 *= 1.01} {print}' \
  "$work/quat/groundtruth.txt" > "$work/gt" &&
  mv "$work/gt" "$work/quat/groundtruth.txt"
fuse_refused "$work/quat/groundtruth.txt, line $gt_line: pose: quaternion" "$work/quat"

copy far
awk -v n="$gt_line" 'NR == n {$2 = 5000} {print}' "$work/far/groundtruth.txt" > "$work/gt" &&
  mv "$work/gt" "$work/far/groundtruth.txt"
fuse_refused "$work/far/groundtruth.txt, line $gt_line: pose: translation" "$work/far"

# Overrides name the option, not camera.json.
for bad in "--fx -5" "--fy 0" "--cx 1000" "--depth-scale 0" "--min-depth-m -1"; do
  option=${bad%% *}
  expect_error_without "camera.json" "$option" fuse --resolution 32 --dataset "$work/data" --out "$work/vol" $bad
done
[ "$(snapshot)" = "$before" ]
# A principal point outside the image but within one image size: a warning, the volume is written.
fuse_small --dataset "$work/data" --out "$work/cx_vol" --cx 70 2> "$work/warn.log" > /dev/null
grep -qF "fuse: warning: --cx = 70 px lies outside the image" "$work/warn.log"

# Without camera.json the message suggests only options fuse has.
copy nocam
rm "$work/nocam/camera.json"
fuse_refused "$work/nocam/camera.json: file not found" "$work/nocam" --fx 50
"$ff" fuse --help > "$work/fuse_help.txt"
suggested=$(grep -o -- '--[a-z][a-z-]*' "$work/err.log" | sort -u)
[ -n "$suggested" ] || { echo "no option suggested:"; cat "$work/err.log"; exit 1; }
for option in $suggested; do
  grep -qF -- "$option" "$work/fuse_help.txt" || { echo "suggested $option is not in fuse --help"; exit 1; }
done
grep -qF "'width' (only camera.json gives it)" "$work/err.log"

# --- scene files --------------------------------------------------------------------------------
mkdir "$work/scene_dir"
expect_error "--scene: $work/scene_dir is a directory" render --scene "$work/scene_dir" --out "$work/r"
echo "cli inputs: all checks passed"
