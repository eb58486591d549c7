#!/usr/bin/env bash
# Every option value is parsed strictly (issue 13): each bad value below is an error whose
# message names the option, the exit status is non-zero and below 128, and an existing valid
# output folder is byte-identical afterwards. Options that do nothing in the chosen mode are
# warned about; --help states ranges and defaults, and the README documents every option of the
# commands it describes.
set -euo pipefail
ff="$1"
here="$(cd "$(dirname "$0")" && pwd)"
readme="$here/../../README.md"
scene="$here/../../host/scenes/paper_cylinder.json"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# A small dataset and a valid volume (the folder every bad fuse below aims at).
"$ff" render --scene "$scene" --out "$work/ds" --max-frames 3 --no-noise > /dev/null
"$ff" fuse --dataset "$work/ds" --out "$work/vol" --resolution 32 > /dev/null
cp -a "$work/vol" "$work/vol.orig"
printf 'x,y,z\n0.0,0.0,0.16\n' > "$work/points.csv"

checks=0
# expect_bad <text the message must contain> <args...>: fails unless the command exits with a
# status in [1, 127], its output contains the text, and $work/vol is unchanged.
expect_bad() {
  local want="$1"
  shift
  local rc=0
  "$ff" "$@" > "$work/out.log" 2>&1 || rc=$?
  if [[ $rc -eq 0 || $rc -ge 128 ]]; then
    echo "FAIL (exit $rc, expected 1..127): forcefield $*"
    cat "$work/out.log"
    exit 1
  fi
  if ! grep -qF -- "$want" "$work/out.log"; then
    echo "FAIL (message lacks '$want'): forcefield $*"
    cat "$work/out.log"
    exit 1
  fi
  if grep -qE 'std::|stod|stoll|bad_alloc|SimConfig|ForceParams\.' "$work/out.log"; then
    echo "FAIL (message shows a C++ internal): forcefield $*"
    cat "$work/out.log"
    exit 1
  fi
  diff -r "$work/vol.orig" "$work/vol" > /dev/null || { echo "FAIL (output folder changed): forcefield $*"; exit 1; }
  checks=$((checks + 1))
}

fuse=(fuse --dataset "$work/ds" --out "$work/vol")
# Integers: hex, exponent, decimals, overflow, negative, empty, missing, trailing garbage.
expect_bad "--resolution" "${fuse[@]}" --resolution 0x40
expect_bad "--resolution" "${fuse[@]}" --resolution 010
expect_bad "--resolution" "${fuse[@]}" --resolution 1e30
expect_bad "--resolution" "${fuse[@]}" --resolution 32.0
expect_bad "--resolution" "${fuse[@]}" --resolution 4294967328
expect_bad "--resolution" "${fuse[@]}" --resolution -32
expect_bad "--resolution" "${fuse[@]}" --resolution=
expect_bad "--resolution" "${fuse[@]}" --resolution
expect_bad "--resolution" "${fuse[@]}" --resolution 32xyz
expect_bad "an integer in [1, 65536]" "${fuse[@]}" --resolution 0
expect_bad "--max-frames" "${fuse[@]}" --max-frames 1e30
expect_bad "--max-frames" "${fuse[@]}" --max-frames 0
expect_bad "--max-frames" "${fuse[@]}" --max-frames 4294967297
expect_bad "--stride" "${fuse[@]}" --stride 4294967298
expect_bad "--stride" "${fuse[@]}" --stride -1
# Lists: exactly the documented count, no empty element, each value strict.
expect_bad "--dims" "${fuse[@]}" --dims 32,32,32,999
expect_bad "--dims" "${fuse[@]}" --dims 32,32
expect_bad "--dims" "${fuse[@]}" --dims 32,,32
expect_bad "--dims" "${fuse[@]}" --dims 32,32,0x20
expect_bad "--min-corner-m" "${fuse[@]}" --min-corner-m -0.6,-0.6,-0.3,5
expect_bad "--min-corner-m" "${fuse[@]}" --min-corner-m -0.6,-0.6
expect_bad "--min-corner-m" "${fuse[@]}" --min-corner-m -0.6,nan,-0.3
expect_bad "--min-corner-m" "${fuse[@]}" --min-corner-m=-0.6,-0.6,-0.3,
# Reals: NaN, inf, garbage, hex, out of range, overflow.
expect_bad "--size-m" "${fuse[@]}" --size-m inf
expect_bad "--size-m" "${fuse[@]}" --size-m 1.2abc
expect_bad "--size-m" "${fuse[@]}" --size-m 0
expect_bad "--truncation-m" "${fuse[@]}" --truncation-m nan
expect_bad "--truncation-m" "${fuse[@]}" --truncation-m 1e400
expect_bad "--truncation-m" "${fuse[@]}" --truncation-m 0.001
expect_bad "--exp-n" "${fuse[@]}" --exp-n -1
expect_bad "--exp-n" "${fuse[@]}" --exp-n 0x3
expect_bad "--max-weight" "${fuse[@]}" --max-weight -1
expect_bad "--fx" "${fuse[@]}" --fx 0
expect_bad "--cx" "${fuse[@]}" --cx 1xyz
expect_bad "--depth-scale" "${fuse[@]}" --depth-scale nan
expect_bad "--min-depth-m" "${fuse[@]}" --min-depth-m 2 --max-depth-m 1
# Choices, flags, conflicts, unknown options, stray words, repeated options.
expect_bad "--merge" "${fuse[@]}" --merge median
expect_bad "--storage" "${fuse[@]}" --storage float16
expect_bad "--resolution" "${fuse[@]}" --resolution 32 --dims 32,32,32
expect_bad "--mesh" "${fuse[@]}" --mesh=1
expect_bad "--bogus" "${fuse[@]}" --bogus 1
expect_bad "unknown option --bogus" fuse --bogus 1  # reported before the missing --dataset
expect_bad "stray" "${fuse[@]}" stray
expect_bad "--resolution" "${fuse[@]}" --resolution 32 --resolution 64
expect_bad "--slices" "${fuse[@]}" --slices q:3
expect_bad "--slices" "${fuse[@]}" --slices z@0x1p3
expect_bad "--slices" "${fuse[@]}" --slices z@nan
expect_bad "--dataset" fuse --out "$work/vol"
expect_bad "--out" fuse --dataset "$work/ds" --out ""

query=(query --volume "$work/vol" --points "$work/points.csv" --out "$work/forces.csv")
expect_bad "--n" "${query[@]}" --n 4294967299
expect_bad "an odd integer in [3, 15]" "${query[@]}" --n 4
expect_bad "--n" "${query[@]}" --n 17
expect_bad "--n" "${query[@]}" --n 0x3
expect_bad "--step" "${query[@]}" --step 4294967298
expect_bad "--step" "${query[@]}" --step 0
expect_bad "--ref-pose" "${query[@]}" --ref-pose 0,0,0,0,0,0,1xyz
expect_bad "--ref-pose" "${query[@]}" --ref-pose 0,0,0,0,0,1
expect_bad "--ref-pose" "${query[@]}" --ref-pose 0,0,0,0,0,0,1,0
expect_bad "--ref-pose" "${query[@]}" --ref-pose 0,0,0,0,0,0,0
expect_bad "--ref-pose" "${query[@]}" --ref-pose 0,0,nan,0,0,0,1
expect_bad "--sigma" "${query[@]}" --sigma nan
expect_bad "--min-observed" "${query[@]}" --min-observed 0
expect_bad "--min-observed" "${query[@]}" --min-observed 1.5
expect_bad "--f-max" "${query[@]}" --f-max inf
expect_bad "--wrench-max" "${query[@]}" --wrench-max -1
expect_bad "--clamp" "${query[@]}" --clamp soft
expect_bad "--backend" "${query[@]}" --backend gpu
expect_bad "--fill" "${query[@]}" --fill magic
expect_bad "--points" query --volume "$work/vol"

sim=(simulate --out "$work/sim")
expect_bad "--frames" "${sim[@]}" --frames 4294967297
expect_bad "--frames" "${sim[@]}" --frames 0
expect_bad "--resolution" "${sim[@]}" --resolution 1e30
expect_bad "--opening" "${sim[@]}" --opening 3
expect_bad "--scenarios" "${sim[@]}" --scenarios reach,reach
expect_bad "--scenarios" "${sim[@]}" --scenarios reach,
expect_bad "--scenarios" "${sim[@]}" --scenarios walk
expect_bad "--aim-error-m" "${sim[@]}" --aim-error-m nan,0,0
expect_bad "--aim-error-m" "${sim[@]}" --aim-error-m 0.02,0.035
expect_bad "--force-rate-hz" "${sim[@]}" --force-rate-hz 0
expect_bad "--force-rate-hz" "${sim[@]}" --force-rate-hz 1001
expect_bad "--inertia-scale" "${sim[@]}" --inertia-scale -1
expect_bad "--robot-gain" "${sim[@]}" --robot-gain nan
expect_bad "--forget-rate" "${sim[@]}" --forget-rate 1
expect_bad "--forget-rate" "${sim[@]}" --forget-rate -0.1
expect_bad "--forget-threshold-mu" "${sim[@]}" --forget-threshold-mu 2
expect_bad "--crossing-overlap-m" "${sim[@]}" --crossing-overlap-m 0.2
expect_bad "--live-rate-hz" "${sim[@]}" --live-rate-hz 0
[[ ! -e "$work/sim" ]] || { echo "FAIL: a refused simulate wrote $work/sim"; exit 1; }

expect_bad "--max-frames" render --scene "$scene" --out "$work/ds2" --max-frames 1e30
expect_bad "is a directory" render --scene "$work/ds" --out "$work/ds2"
expect_bad "--scene" render --scene "$work/ds" --out "$work/ds2"
expect_bad "--out" render --scene "$scene"
expect_bad "--frames" demo --out "$work/demo" --frames 0
expect_bad "--resolution" demo --out "$work/demo" --resolution 0x80
expect_bad "--storage" demo --out "$work/demo" --storage f16
expect_bad "is a directory" demo --out "$work/demo" --scene "$work/ds"
expect_bad "--device" devices --device ""
[[ ! -e "$work/ds2" && ! -e "$work/demo" ]] || { echo "FAIL: a refused command wrote output"; exit 1; }

# Options that do nothing in the chosen mode: a warning, and --exp-n is not recorded as applied.
"$ff" fuse --dataset "$work/ds" --out "$work/avg" --resolution 16 --merge average --exp-n 2 --slices-csv \
  > /dev/null 2> "$work/warn.log"
grep -qF -- "warning: --exp-n" "$work/warn.log" || { echo "FAIL: no --exp-n warning"; cat "$work/warn.log"; exit 1; }
grep -qF -- "warning: --slices-csv" "$work/warn.log" || { echo "FAIL: no --slices-csv warning"; exit 1; }
grep -q '"exp_n": 3.0' "$work/avg/volume.json" || { echo "FAIL: --exp-n 2 written for average"; exit 1; }
"$ff" query --volume "$work/vol" --points "$work/points.csv" --cpu --backend device > /dev/null 2> "$work/warn.log"
grep -qF -- "warning: --backend" "$work/warn.log" || { echo "FAIL: no --backend warning with --cpu"; exit 1; }
checks=$((checks + 4))

# Both spellings give the same result.
"$ff" query --volume "$work/vol" --points "$work/points.csv" --cpu --n 5 --step=1 > "$work/a.csv" 2> /dev/null
"$ff" query --volume="$work/vol" --points="$work/points.csv" --cpu --n=5 --step 1 > "$work/b.csv" 2> /dev/null
cmp -s "$work/a.csv" "$work/b.csv" || { echo "FAIL: --name VALUE and --name=VALUE differ"; exit 1; }

# --help states ranges and the real defaults, and the README documents every option of the
# commands it describes.
"$ff" fuse --help > "$work/help.txt"
grep -qF -- "--resolution N=256" "$work/help.txt" || { echo "FAIL: fuse --help lacks the default 256"; exit 1; }
"$ff" query --help > "$work/help.txt"
grep -qF -- "at most 1024" "$work/help.txt" || { echo "FAIL: query --help lacks the 1024-point limit"; exit 1; }
grep -qF -- "an odd integer in [3, 15]" "$work/help.txt" || { echo "FAIL: query --help lacks n's range"; exit 1; }
for command in fuse query render; do
  for option in $("$ff" "$command" --help | grep -oE '^  (-h,)?--[a-z0-9-]+' | sed 's/^ *\(-h,\)\?//'); do
    [[ "$option" == "--help" ]] && continue
    grep -qF -- "\`$option" "$readme" || { echo "FAIL: README does not document $command $option"; exit 1; }
  done
done
checks=$((checks + 5))
echo "cli options: all $checks checks passed"
