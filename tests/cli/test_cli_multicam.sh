#!/usr/bin/env bash
# Several cameras into one volume (issue 15, scenario c): `fuse --dataset A --dataset B` fuses the
# frames of both, interleaved by timestamp, each with its own camera.json and poses. Checked here:
#   - two cameras on opposite sides of a cylinder leave fewer unobserved band voxels than either;
#   - the interleaved fusion equals, bit for bit, one dataset holding the same frames in timestamp
#     order fused through the single-camera path;
#   - an intrinsics override with several datasets, too many datasets and bad forgetting values are
#     refused with a message naming the option;
#   - render draws a scene's moving solids at each frame's timestamp.
set -euo pipefail
ff="$1"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# scene <start_deg> <end_deg>: a cylinder on a plane seen by a 64x48 camera along an arc, no noise.
scene() {
  cat <<EOF
{
  "solids": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]},
             {"type": "cylinder", "base_center": [0, 0, 0], "axis": [0, 0, 1], "radius": 0.08, "height": 0.2}],
  "camera": {"width": 64, "height": 48, "fx": 50, "fy": 50, "cx": 31.5, "cy": 23.5,
             "min_depth_m": 0.1, "max_depth_m": 3.0},
  "trajectory": {"type": "orbit", "center": [0, 0, 0.1], "radius_m": 0.8, "height_m": 0.4,
                 "start_deg": $1, "end_deg": $2, "frames": 4},
  "noise": {"model": "none"}
}
EOF
}
scene 0 60 > "$work/a.json"
scene 180 240 > "$work/b.json"
"$ff" render --scene "$work/a.json" --out "$work/A" > /dev/null 2>&1
"$ff" render --scene "$work/b.json" --out "$work/B" > /dev/null 2>&1
# Camera B runs half a frame (1/60 s) after camera A: shift its depth and pose timestamps.
for f in depth.txt groundtruth.txt; do
  awk '/^#/ {print; next} {$1 = sprintf("%.6f", $1 + 1.0 / 60); print}' "$work/B/$f" > "$work/B/$f.tmp"
  mv "$work/B/$f.tmp" "$work/B/$f"
done

fuse_small() {
  "$ff" fuse --resolution 32 --size-m 0.64 --min-corner-m -0.32,-0.32,-0.04 --truncation-m 0.06 --merge average "$@"
}
fuse_small --dataset "$work/A" --out "$work/vA" > /dev/null
fuse_small --dataset "$work/B" --out "$work/vB" > /dev/null
fuse_small --dataset "$work/A" --dataset "$work/B" --out "$work/vAB" > "$work/ab.log"
grep -q "camera 1" "$work/ab.log" || { cat "$work/ab.log"; echo "FAIL: fuse does not report the second camera"; exit 1; }
# Forgetting with each "came" rule (docs/merging.md): both run and say which.
for came in seen-through always; do
  fuse_small --dataset "$work/A" --dataset "$work/B" --out "$work/vF" --forget-rate 0.5 --forget-came "$came" \
    > "$work/f.log"
  grep -q "came $came" "$work/f.log" || { cat "$work/f.log"; echo "FAIL: fuse does not report --forget-came"; exit 1; }
done

# The same frames as one dataset, in timestamp order (both cameras have the same intrinsics).
mkdir -p "$work/C"
cp "$work/A/camera.json" "$work/C/"
cp -r "$work/A/depth" "$work/C/depth_a"
cp -r "$work/B/depth" "$work/C/depth_b"
{
  echo "# timestamp filename"
  { awk '!/^#/ {print $1, "depth_a/" substr($2, 7)}' "$work/A/depth.txt"
    awk '!/^#/ {print $1, "depth_b/" substr($2, 7)}' "$work/B/depth.txt"; } | sort -n
} > "$work/C/depth.txt"
{
  echo "# timestamp tx ty tz qx qy qz qw"
  cat "$work/A/groundtruth.txt" "$work/B/groundtruth.txt" | grep -v '^#' | sort -n
} > "$work/C/groundtruth.txt"
fuse_small --dataset "$work/C" --out "$work/vC" > /dev/null

/usr/bin/python3 - "$work" <<'EOF'
import json, sys
import numpy as np
work = sys.argv[1]
def load(name):
    return np.load(f"{work}/{name}/tsdf.npy"), np.load(f"{work}/{name}/weight.npy")
cfg = json.load(open(f"{work}/vA/volume.json"))
dims, h = cfg["dims"], cfg["voxel_size_m"]
mu = cfg["truncation_m"]
corner = np.array(cfg["min_corner_m"])
i, j, k = np.meshgrid(*[np.arange(n) for n in dims], indexing="ij")
x, y, z = (corner[a] + h * (g + 0.5) for a, g in enumerate((i, j, k)))
# Analytic distance: the plane z = 0 and the capped cylinder r = 0.08, z in [0, 0.2].
radial, axial = np.hypot(x, y) - 0.08, np.maximum(-z, z - 0.2)
cyl = np.minimum(np.maximum(radial, axial), 0) + np.hypot(np.maximum(radial, 0), np.maximum(axial, 0))
sdf = np.minimum(z, cyl)
band = (np.abs(sdf) < 0.5 * mu) & (cyl < 0.5 * mu)  # the cylinder's band
unobserved = {n: int((band & (load(n)[1] == 0)).sum()) for n in ("vA", "vB", "vAB")}
print("unobserved band voxels of the cylinder:", unobserved, "of", int(band.sum()))
assert unobserved["vAB"] < min(unobserved["vA"], unobserved["vB"]), unobserved
ab, c = load("vAB"), load("vC")
assert np.array_equal(ab[0].view(np.uint32), c[0].view(np.uint32)), "tsdf differs from the single-camera path"
assert np.array_equal(ab[1].view(np.uint32), c[1].view(np.uint32)), "weight differs from the single-camera path"
assert json.load(open(f"{work}/vAB/volume.json"))["frames"] == 8
EOF

expect_error() {
  local pattern="$1" status=0
  shift
  "$ff" "$@" > "$work/err.log" 2>&1 || status=$?
  if [[ $status -eq 0 || $status -ge 128 ]] || ! grep -q -- "$pattern" "$work/err.log"; then
    echo "FAIL: '$*' exited $status without '$pattern':"
    cat "$work/err.log"
    exit 1
  fi
}
expect_error "--fx" fuse --dataset "$work/A" --dataset "$work/B" --out "$work/x" --fx 60
many=()
for n in $(seq 17); do many+=(--dataset "$work/A"); done
expect_error "at most 16" fuse "${many[@]}" --out "$work/x"
expect_error "--forget-rate" fuse --dataset "$work/A" --out "$work/x" --forget-rate 1
expect_error "--forget-rate" fuse --dataset "$work/A" --out "$work/x" --forget-rate -0.1
expect_error "--forget-threshold-mu" fuse --dataset "$work/A" --out "$work/x" --forget-threshold-mu 2
expect_error "--forget-came" fuse --dataset "$work/A" --out "$work/x" --forget-rate 0.5 --forget-came sometimes
[[ ! -e "$work/x" ]] || { echo "FAIL: a refused run wrote its output"; exit 1; }
# A solid that moves (scene_json.h's "motion"): render draws each frame at its timestamp. A fixed
# camera, a sphere that exists from frame 2 (t = 2/30 s): frames 0 and 1 are the same, frame 2 not.
cat > "$work/moving.json" <<'EOF'
{
  "solids": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]},
             {"type": "sphere", "center": [0, 0, 0.1], "radius": 0.1, "motion": {"from_s": 0.05}}],
  "camera": {"width": 64, "height": 48, "fx": 50, "fy": 50, "cx": 31.5, "cy": 23.5,
             "min_depth_m": 0.1, "max_depth_m": 3.0},
  "trajectory": {"type": "orbit", "center": [0, 0, 0], "radius_m": 0.8, "height_m": 0.5,
                 "start_deg": 0, "end_deg": 0, "frames": 3},
  "noise": {"model": "none"}
}
EOF
"$ff" render --scene "$work/moving.json" --out "$work/M" > "$work/render.log" 2>&1
grep -q "moving solids" "$work/render.log" || { cat "$work/render.log"; exit 1; }
pngs=("$work"/M/depth/*.png)
cmp -s "${pngs[0]}" "${pngs[1]}" || { echo "FAIL: frames 0 and 1 of a static stretch differ"; exit 1; }
if cmp -s "${pngs[1]}" "${pngs[2]}"; then echo "FAIL: the sphere that appears at frame 2 is not rendered"; exit 1; fi
echo "multicam: ok"
