#include "machine.h"

#include <algorithm>
#include <barrier>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <limits>
#include <thread>
#include <vector>

#include "forcefield/bandwidth.h"
#include "forcefield/error.h"
#include "forcefield/parallel_for.h"

namespace bench_fusion {
namespace {

std::string run_command(const std::string& cmd) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return out;
  char buf[256];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  pclose(p);
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

// ---- STREAM-like host copy ---------------------------------------------------------------------
json measure_host_copy(uint64_t bytes, int repeats, int threads) {
  std::vector<unsigned char> a(bytes, 1), b(bytes, 0);  // first touch of every page, untimed
  auto best_gbps = [&](int t_count) {
    double best_s = std::numeric_limits<double>::infinity();
    const uint64_t chunk = (bytes / static_cast<uint64_t>(t_count)) & ~uint64_t{63};
    auto part = [&](int t) {
      const uint64_t first = chunk * static_cast<uint64_t>(t);
      const uint64_t len = t == t_count - 1 ? bytes - first : chunk;
      std::memcpy(b.data() + first, a.data() + first, len);
    };
    // The barrier stays: every repeat starts and ends with all parts at it, so the timed copy
    // excludes thread start-up and no part of one repeat overlaps the next. That needs all t_count
    // parts running at once, one per thread: parallel_for_chunks over [0, t_count) with t_count
    // threads runs part t on thread t (part 0, the timed one, on this thread).
    std::barrier sync(t_count);
    ff::parallel_for_chunks(0, t_count, t_count, [&](int64_t, int64_t, int t) {
      for (int r = 0; r < repeats; ++r) {
        const auto t0 = std::chrono::steady_clock::now();
        sync.arrive_and_wait();
        part(t);
        sync.arrive_and_wait();
        if (t == 0)
          best_s = std::min(best_s, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      }
    });
    return 2.0 * to_d(bytes) / best_s / 1e9;
  };
  json j;
  j["array_bytes"] = bytes;
  j["repeats"] = repeats;
  j["method"] = "memcpy between two arrays, best of repeats, (bytes read + bytes written) per second";
  j["single_thread_gb_per_s"] = best_gbps(1);
  j["all_threads"] = threads;
  j["all_threads_gb_per_s"] = best_gbps(threads);
  volatile unsigned char sink = b[bytes / 2];  // keep the copies observable
  (void)sink;
  return j;
}

}  // namespace

Limits measure_limits(ff::Engine& engine, bool quick, int threads, json& out) {
  Limits lim;
  const uint64_t host_bytes = quick ? kQuickHostCopyBytes : kHostCopyBytes;
  progress("limits: host memcpy of 2 x %llu MiB, 1 and %d threads", (unsigned long long)(host_bytes >> 20), threads);
  json host = measure_host_copy(host_bytes, kCopyRepeats, threads);
  lim.host_copy_1t_gbps = host["single_thread_gb_per_s"].get<double>();
  lim.host_copy_all_gbps = host["all_threads_gb_per_s"].get<double>();
  progress("limits: host copy %.2f GB/s (1 thread), %.2f GB/s (%d threads)", lim.host_copy_1t_gbps,
           lim.host_copy_all_gbps, threads);
  out["host_copy"] = host;
  uint64_t dev_bytes = quick ? kQuickDeviceCopyBytes : kDeviceCopyBytes;
  json dev;
  dev["buffer_bytes"] = dev_bytes;
  dev["repeats"] = kCopyRepeats;
  dev["method"] =
      engine.device().limits.timestamps
          ? "vkCmdCopyBuffer device-local -> device-local, GPU timestamps, best of repeats, (read + written) bytes/s"
          : "vkCmdCopyBuffer device-local -> device-local, host wall submit->fence, best of repeats";
  try {
    lim.device_copy_gbps = ff::measure_device_copy_bandwidth_gbps(engine, dev_bytes, kCopyRepeats);
    dev["gb_per_s"] = lim.device_copy_gbps;
    progress("limits: device copy %.2f GB/s", lim.device_copy_gbps);
  } catch (const ff::Error& e) {
    dev["gb_per_s"] = nullptr;
    dev["error"] = e.what();
    progress("limits: device copy failed: %s", e.what());
  }
  out["device_copy"] = dev;
  return lim;
}

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  for (const char* key : {"model name", "Hardware", "Processor", "cpu model"}) {
    in.clear();
    in.seekg(0);
    while (std::getline(in, line)) {
      if (line.rfind(key, 0) == 0) {
        const auto colon = line.find(':');
        if (colon != std::string::npos) {
          std::string v = line.substr(colon + 1);
          v.erase(0, v.find_first_not_of(" \t"));
          if (!v.empty()) return v;
        }
      }
    }
  }
  return "unknown";
}

int cpuinfo_processors() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  int n = 0;
  while (std::getline(in, line)) n += line.rfind("processor", 0) == 0;
  return n;
}

uint64_t memory_total_bytes() {
  std::ifstream in("/proc/meminfo");
  std::string key;
  uint64_t kib = 0;
  while (in >> key) {
    if (key == "MemTotal:") {
      in >> kib;
      return kib * 1024;
    }
    in.ignore(std::numeric_limits<std::streamsize>::max(), '\n');
  }
  return 0;
}

// /proc/loadavg's three load averages: other work on the machine skews every timing.
json load_average() {
  std::ifstream in("/proc/loadavg");
  double a = 0, b = 0, c = 0;
  if (!(in >> a >> b >> c)) return nullptr;
  return json{{"1_min", a}, {"5_min", b}, {"15_min", c}};
}

std::string utc_now_iso8601() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

int worker_threads() {
  if (const char* lp = std::getenv("LP_NUM_THREADS"); lp && *lp) {
    const int n = std::atoi(lp);
    if (n > 0) return n;
  }
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

json git_state() {
  const std::string dir = FORCEFIELD_SOURCE_DIR;
  const std::string rev = run_command("git -C '" + dir + "' rev-parse HEAD 2>/dev/null");
  return {{"revision", rev.empty() ? "unknown" : rev},
          {"dirty", !run_command("git -C '" + dir + "' status --porcelain --untracked-files=no 2>/dev/null").empty()}};
}

}  // namespace bench_fusion
