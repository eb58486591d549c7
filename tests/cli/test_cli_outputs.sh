#!/usr/bin/env bash
# Outputs are written atomically (issue 13), through the command line: an existing output folder
# is byte-identical after every failed write (a file-size limit, a read-only file, a read-only
# parent, a foreign folder, an unusable --out caught before fusing), a re-fuse leaves no stale
# file, and `query` refuses a volume whose files do not belong together. Every refusal exits with
# a status in 1..127 and names the path. Runs as root too: the read-only cases go by the mode
# bits (which root's writes ignore, so forcefield checks them itself), the size limit by ulimit -f.
set -euo pipefail
ff="$1"
here="$(cd "$(dirname "$0")" && pwd)"
scene="$here/../../host/scenes/paper_cylinder.json"
work=$(mktemp -d)
cleanup() {
  mountpoint -q "$work/small" 2> /dev/null && umount "$work/small"
  chmod -R u+w "$work" 2> /dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT

fail() {
  echo "FAIL: $*"
  exit 1
}
# expect_refusal <text> <command...>: exit status 1..127 and <text> in the output.
expect_refusal() {
  local text="$1"
  shift
  local rc=0
  "$@" > "$work/err.log" 2>&1 || rc=$?
  if [ "$rc" -eq 0 ] || [ "$rc" -ge 128 ]; then
    cat "$work/err.log"
    fail "expected an exit status in 1..127, got $rc: $*"
  fi
  grep -qF -- "$text" "$work/err.log" || {
    cat "$work/err.log"
    fail "missing '$text' in the message of: $*"
  }
}
# unchanged <dir> <copy>: byte-identical to the copy, and no staging folder left beside it.
unchanged() {
  diff -r "$1" "$2" > /dev/null || fail "$1 changed"
  if ls -A "$(dirname "$1")" | grep -q "^\.$(basename "$1")\.\(tmp\|old\)-"; then
    ls -A "$(dirname "$1")"
    fail "a staging folder was left beside $1"
  fi
}

# A small dataset and a valid volume (0.64 m at 32^3: voxel 2 cm, mu 0.1 m).
"$ff" render --scene "$scene" --out "$work/ds" --max-frames 3 --no-noise > /dev/null
fuse=("$ff" fuse --dataset "$work/ds" --resolution 32 --size-m 0.64 --truncation-m 0.1)
mkdir "$work/p"
vol="$work/p/vol"
"${fuse[@]}" --out "$vol" --merge average > /dev/null
cp -a "$vol" "$work/average.ref"
# Each failing attempt asks for a different volume (minimum merging): had it written anything,
# the folder would differ from the copy.

# A file-size limit (as a full disk) while tsdf.npy (131 kB) is written: nothing changes.
expect_refusal "$vol/tsdf.npy: write failed: File too large" \
  bash -c 'ulimit -f 64 && exec "$@"' limit "${fuse[@]}" --out "$vol" --merge minimum
grep -qF "was left unchanged" "$work/err.log" || fail "the size-limit message does not say the output is unchanged"
unchanged "$vol" "$work/average.ref"

# A read-only file in the target.
chmod a-w "$vol/weight.npy"
expect_refusal "$vol/weight.npy is read-only" "${fuse[@]}" --out "$vol" --merge minimum
chmod u+w "$vol/weight.npy"
unchanged "$vol" "$work/average.ref"

# A read-only parent.
chmod 555 "$work/p"
expect_refusal "parent directory $work/p is" "${fuse[@]}" --out "$vol" --merge minimum
chmod 755 "$work/p"
unchanged "$vol" "$work/average.ref"

# A non-empty folder that is not a forcefield output is refused, not replaced.
mkdir "$work/mine"
echo "precious" > "$work/mine/notes.txt"
cp -a "$work/mine" "$work/mine.ref"
expect_refusal "$work/mine: is not empty and is not a forcefield output" "${fuse[@]}" --out "$work/mine"
unchanged "$work/mine" "$work/mine.ref"

# An unusable --out is refused before anything is read or fused: /proc, a path under a file, a
# file, the dataset itself.
for out in /proc/forcefield-test-out "$vol/tsdf.npy/x" "$vol/tsdf.npy" "$work/ds"; do
  expect_refusal "--out $out" "${fuse[@]}" --out "$out"
  if grep -q "fuse: frame\|frames from" "$work/err.log"; then
    cat "$work/err.log"
    fail "--out $out was refused only after fusing"
  fi
done
grep -qF "holds --dataset" "$work/err.log" || fail "--out DATASET: the message does not say it holds the dataset"
unchanged "$vol" "$work/average.ref"
[ -f "$work/ds/depth.txt" ] || fail "the dataset was touched"

# A re-fuse replaces the whole folder: the slices and mesh of one run are gone after the next.
"${fuse[@]}" --out "$vol" --merge minimum --mesh --slices z:16 > /dev/null
[ -f "$vol/mesh.ply" ] && [ -f "$vol/slice_z_16.png" ] || fail "--mesh/--slices wrote nothing"
grep -q '"merge": "minimum"' "$vol/volume.json" || fail "the re-fuse did not replace the volume"
python3 "$here/check_volume.py" "$vol" > /dev/null
cp -a "$vol" "$work/minimum.ref"
"${fuse[@]}" --out "$vol" --merge average > /dev/null
[ ! -e "$vol/mesh.ply" ] && [ ! -e "$vol/slice_z_16.png" ] || fail "stale mesh.ply / slice PNG after a re-fuse"
[ -f "$vol/.forcefield-output" ] || fail "no marker in the output"

# render too: re-rendering fewer frames leaves none of the earlier ones.
"$ff" render --scene "$scene" --out "$work/ds" --max-frames 2 --no-noise > /dev/null
[ "$(ls "$work/ds/depth" | wc -l)" -eq 2 ] || fail "stale depth PNGs after a re-render"

# query refuses volume folders whose files do not belong together, naming the file.
printf 'x,y,z\n0,0,0.1\n' > "$work/points.csv"
query=("$ff" query --points "$work/points.csv" --cpu)
"${query[@]}" --volume "$vol" > /dev/null  # the intact volume is read
cp -a "$vol" "$work/mix"
# tsdf.npy from another volume of the same grid (their weights agree: both count observations).
cmp -s "$work/minimum.ref/tsdf.npy" "$vol/tsdf.npy" && fail "the two volumes' tsdf.npy do not differ"
cp "$work/minimum.ref/tsdf.npy" "$work/mix/tsdf.npy"
expect_refusal "$work/mix/tsdf.npy: CRC-32" "${query[@]}" --volume "$work/mix"
cp -a "$vol" "$work/cut"
truncate -s -64 "$work/cut/tsdf.npy"
expect_refusal "$work/cut/tsdf.npy: is " "${query[@]}" --volume "$work/cut"
cp -a "$vol" "$work/storage"
sed -i 's/"storage": "float32"/"storage": "compact16"/' "$work/storage/volume.json"
expect_refusal "$work/storage/volume.json: storage is compact16" "${query[@]}" --volume "$work/storage"
cp -a "$vol" "$work/mu"
sed -i 's/"truncation_m": 0.1\b/"truncation_m": 0.05/' "$work/mu/volume.json"
grep -q '"truncation_m": 0.05' "$work/mu/volume.json" || fail "could not edit truncation_m"
expect_refusal "$work/mu/tsdf.npy: |tsdf| reaches" "${query[@]}" --volume "$work/mu"

# Too little free space: refused before the run starts, saying how much is needed. Needs a small
# filesystem: a 2 MiB tmpfs where this user may mount one (root in CI), else skipped visibly.
mkdir "$work/small"
if mount -t tmpfs -o size=2M tmpfs "$work/small" 2> /dev/null; then
  expect_refusal "not enough free space: the demo with --volumes needs about 8.1 GiB" \
    "$ff" demo --out "$work/small/demo" --volumes
  if grep -q "demo: render" "$work/err.log"; then fail "the free space was checked only after rendering"; fi
  [ -z "$(ls -A "$work/small")" ] || fail "the refused demo left files behind"
  umount "$work/small"
else
  echo "cli outputs: SKIPPED the free-space case (cannot mount a tmpfs here)"
fi
echo "cli outputs: all checks passed"
