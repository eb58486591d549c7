#!/usr/bin/env bash
# The robot's own body through the command line (issue 15, scenario b; docs/self_filter.md):
# `render --robot panda` puts the posed arm into a scene and writes joints.txt; `fuse --robot panda`
# masks the arm out of every frame, so the fused volume holds (almost) no surface where the arm
# is, while the table and a box beside it stay. Bad robot input is refused naming the option.
set -euo pipefail
ff="$1"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# The scene (shared with tests/service/test_service_self_filter.cpp and the Python end-to-end
# test): the ready-pose arm's table with a box beside it, four views on an arc.
cp "$(dirname "$0")/../support/robot_scene.json" "$work/scene.json"
"$ff" render --scene "$work/scene.json" --out "$work/data" --robot panda > /dev/null 2>&1
[[ -f "$work/data/joints.txt" ]] || { echo "FAIL: render --robot wrote no joints.txt"; exit 1; }
grep -vc '^#' "$work/data/joints.txt" | grep -qx 4 || { echo "FAIL: joints.txt needs one state per frame"; exit 1; }

fuse_small() {
  "$ff" fuse --resolution 48 --size-m 1.44 --min-corner-m -0.52,-0.72,-0.06 --truncation-m 0.08 --merge average "$@"
}
fuse_small --dataset "$work/data" --out "$work/plain" > /dev/null
fuse_small --dataset "$work/data" --out "$work/filtered" --robot panda --robot-margin-m 0.03 > "$work/fuse.log"
grep -q "pixels on or near the robot masked" "$work/fuse.log" || { cat "$work/fuse.log"; exit 1; }

/usr/bin/python3 - "$work" <<'EOF'
import json, sys
import numpy as np
work = sys.argv[1]
cfg = json.load(open(f"{work}/plain/volume.json"))
dims, h, mu = cfg["dims"], cfg["voxel_size_m"], cfg["truncation_m"]
corner = np.array(cfg["min_corner_m"])
i, j, k = np.meshgrid(*[np.arange(n) for n in dims], indexing="ij")
x, y, z = (corner[a] + h * (g + 0.5) for a, g in enumerate((i, j, k)))
# Where the ready-pose arm stands (base at the origin, hand at x = 0.31 m): a box around it, above
# the table's band and away from the other box.
arm = (x > -0.2) & (x < 0.45) & (np.abs(y) < 0.15) & (z > 0.25) & (z < 1.0)
# The other box's own band, which must stay.
box = (np.abs(x - 0.45) < 0.1 + mu) & (np.abs(y + 0.35) < 0.1 + mu) & (z > 0.12) & (z < 0.2 + mu)
def surface(name, region):
    t, w = np.load(f"{work}/{name}/tsdf.npy"), np.load(f"{work}/{name}/weight.npy")
    return int(((w > 0) & (np.abs(t) < 0.5 * mu) & region).sum())
plain, filtered = surface("plain", arm), surface("filtered", arm)
box_plain, box_filtered = surface("plain", box), surface("filtered", box)
print(f"surface voxels where the arm is: {plain} unfiltered, {filtered} filtered; at the box: "
      f"{box_plain} and {box_filtered}")
assert plain > 200, "the arm must be fused without the filter for the test to mean anything"
assert filtered <= plain // 20, (plain, filtered)
assert box_filtered >= 0.9 * box_plain > 0, (box_plain, box_filtered)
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
cp -r "$work/data" "$work/nojoints" && rm "$work/nojoints/joints.txt"
expect_error "joints.txt" fuse --dataset "$work/nojoints" --out "$work/x" --robot panda
# serve: a replayed dataset needs its joints.txt, and a bad base pose is refused before serving.
mkdir -m 700 "$work/rt"
XDG_RUNTIME_DIR="$work/rt" expect_error "joints.txt" serve --name robot-test-$$ --resolution 16 \
  --replay "$work/nojoints" --robot panda
XDG_RUNTIME_DIR="$work/rt" expect_error "--robot-base" serve --name robot-test-$$ --resolution 16 --robot panda \
  --robot-base 0,0,0,0,0,0,2
expect_error "--robot-base" fuse --dataset "$work/data" --out "$work/x" --robot panda --robot-base 0,0,0,0,0,0,2
# The hidden decay (docs/merging.md, "What the robot hides"): runs with --robot, refuses bad rates
# naming the option, and warns that it does nothing without --robot.
fuse_small --dataset "$work/data" --out "$work/hidden" --robot panda --robot-hidden-decay 0.2 > /dev/null
[[ -f "$work/hidden/tsdf.npy" ]] || { echo "FAIL: fuse --robot-hidden-decay wrote no volume"; exit 1; }
expect_error "--robot-hidden-decay" fuse --dataset "$work/data" --out "$work/x" --robot panda --robot-hidden-decay 1
expect_error "--robot-hidden-decay" fuse --dataset "$work/data" --out "$work/x" --robot panda --robot-hidden-decay -0.1
fuse_small --dataset "$work/data" --out "$work/nohidden" --robot-hidden-decay 0.2 > "$work/warn.log" 2>&1
grep -q -- "--robot-hidden-decay.*does nothing without --robot" "$work/warn.log" || { cat "$work/warn.log"; exit 1; }
echo '{"capsules": [{"frame": "link9", "p0": [0, 0, 0], "p1": [0, 0, 0.1], "radius": 0.05}]}' > "$work/bad.json"
expect_error "link9" fuse --dataset "$work/data" --out "$work/x" --robot "$work/bad.json"
echo "0.000000 0 0 0" > "$work/data/joints.txt"
expect_error "joints.txt" fuse --dataset "$work/data" --out "$work/x" --robot panda
[[ ! -e "$work/x" ]] || { echo "FAIL: a refused run wrote its output"; exit 1; }
echo "robot: ok"
