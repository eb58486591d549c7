#pragma once
// The machine bench_fusion runs on: its facts (CPU, memory, load, threads, time, git state) and
// its limits, measured in the same run as the figures that are divided by them:
//   host copy: memcpy of two 256 MiB arrays, best of 5, (read + written bytes)/s, on 1 thread and
//   on all threads (the array split in equal parts); device copy: vkCmdCopyBuffer of a 128 MiB
//   device-local buffer, GPU timestamps, best of 5, (read + written)/s
//   (measure_device_copy_bandwidth_gbps in forcefield/bandwidth.h).
#include <cstdint>
#include <string>

#include "common.h"
#include "forcefield/engine.h"

namespace bench_fusion {

constexpr uint64_t kHostCopyBytes = 256ull << 20;  // per array
constexpr uint64_t kDeviceCopyBytes = 128ull << 20;
constexpr int kCopyRepeats = 5;
constexpr uint64_t kQuickHostCopyBytes = 32ull << 20;
constexpr uint64_t kQuickDeviceCopyBytes = 16ull << 20;

struct Limits {
  double host_copy_1t_gbps = 0, host_copy_all_gbps = 0, device_copy_gbps = 0;
};

// Both copy probes (small arrays with `quick`); what they measured goes into `out` (bench.json's
// "limits": host_copy, device_copy). A failed device copy is recorded there and leaves 0.
Limits measure_limits(ff::Engine& engine, bool quick, int threads, json& out);

std::string cpu_model();
int cpuinfo_processors();
uint64_t memory_total_bytes();
// /proc/loadavg's three load averages: other work on the machine skews every timing.
json load_average();
std::string utc_now_iso8601();
// LP_NUM_THREADS when set (lavapipe's worker count), else every hardware thread.
int worker_threads();
// {"revision", "dirty"} of the source tree bench_fusion was built from.
json git_state();

}  // namespace bench_fusion
