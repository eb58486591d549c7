#!/usr/bin/env bash
# The machine's own wake-up latency, the floor under any real-time figure of bench_service
# (docs/bench_service.md, "The machine's floor"). Runs cyclictest (Debian's rt-tests: one
# SCHED_FIFO thread per CPU waking every 1 ms on an absolute timer, measuring how late it runs)
# first on the idle machine, then while `bench_service` keeps `forcefield serve` integrating a 512³
# volume at 30 Hz, and prints p50 / p99 / p99.9 / p99.99 / max per CPU for each. Nothing of
# forcefield runs inside the measured threads: a p99.9 above 500 µs here means no program on this
# machine can meet libfranka's budget at that percentile.
#
#   benchmarks/platform_latency.sh [SECONDS] [BUILD_DIR]     (default 60 s, build/)
# Needs root (or an rtprio limit) for SCHED_FIFO; installs rt-tests when missing.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"
build="${2:-build}"
if ! command -v cyclictest >/dev/null; then
  if [[ $(id -u) -eq 0 ]]; then apt-get install -y rt-tests >/dev/null; else sudo apt-get install -y rt-tests >/dev/null; fi
fi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

summarise() {  # summarise <label> <cyclictest histogram output>
  /usr/bin/python3 - "$1" "$2" <<'EOF'
import sys
label, path = sys.argv[1], sys.argv[2]
lines = open(path).read().splitlines()
rows = [l.split() for l in lines if l[:1].isdigit()]
maxima = next((l.split()[3:] for l in lines if l.startswith('# Max Latencies:')), [])
overflows = next((l.split()[3:] for l in lines if l.startswith('# Histogram Overflows:')), [])
for cpu in range(len(rows[0]) - 1):
    hist = [(int(r[0]), int(r[cpu + 1])) for r in rows]
    over = int(overflows[cpu]) if cpu < len(overflows) else 0
    total = sum(n for _, n in hist) + over
    def pct(q):
        acc = 0
        for us, n in hist:
            acc += n
            if acc >= q * total:
                return str(us)
        return '>%d' % hist[-1][0]
    mx = int(maxima[cpu]) if cpu < len(maxima) else -1
    print(f"{label:>6} cpu {cpu}: {total} wake-ups, p50 {pct(.5)} us, p99 {pct(.99)} us, "
          f"p99.9 {pct(.999)} us, p99.99 {pct(.9999)} us, max {mx} us")
EOF
}

echo "platform_latency: cyclictest for ${seconds} s on the idle machine ..."
cyclictest -m -S -p 80 -i 1000 -D "$seconds" -q -h 20000 >"$out/idle.txt"
summarise idle "$out/idle.txt"

echo "platform_latency: cyclictest for ${seconds} s while forcefield serve integrates 512³ at 30 Hz ..."
"$build/benchmarks/bench_service" --resolution 512 --seconds $((seconds + 40)) --frame-rates 30 \
  --out "$out/bench" >"$out/bench.log" 2>&1 &
bench=$!
sleep 30  # the service starts and the volume is allocated
cyclictest -m -S -p 80 -i 1000 -D "$seconds" -q -h 20000 >"$out/load.txt"
summarise loaded "$out/load.txt"
if ! wait "$bench"; then
  echo "platform_latency: bench_service failed; its log ends:"
  tail -n 3 "$out/bench.log"
fi
