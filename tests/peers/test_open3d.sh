#!/usr/bin/env bash
# Peer cross-check: render the paper's scene, fuse it with `--merge average`, fuse the same dataset
# with Open3D's UniformTSDFVolume (Debian python3-open3d) and compare near the surface.
set -euo pipefail
ff="$1"
here="$(cd "$(dirname "$0")" && pwd)"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$ff" render --scene "$here/../../host/scenes/paper_cylinder.json" --out "$work/dataset" --max-frames 10 > /dev/null
"$ff" fuse --dataset "$work/dataset" --out "$work/ours" --resolution 96 --size-m 1.2 \
  --min-corner-m -0.6,-0.6,-0.3 --truncation-m 0.15 --merge average > /dev/null
python3 "$here/open3d_crosscheck.py" "$work/dataset" "$work/ours"
