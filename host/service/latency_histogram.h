#pragma once
// A latency histogram a real-time thread can record into without allocating, locking or making a
// system call: 1 µs bins up to kMaxLatencyUs, one overflow bin, relaxed atomic counters.
//
// Thread safety: record() from any number of threads at once; percentile()/count() from any thread
// at the same time (they see each bin as of some moment; the set of bins is not one snapshot,
// which is what a statistic needs).
#include <array>
#include <atomic>
#include <cstdint>

namespace forcefield::service {

class LatencyHistogram {
 public:
  static constexpr int64_t kMaxLatencyUs = 20'000;

  void record(int64_t latency_ns) {
    int64_t us = latency_ns / 1000;
    if (us < 0) us = 0;
    if (us > kMaxLatencyUs) us = kMaxLatencyUs;  // the overflow bin
    bins_[static_cast<size_t>(us)].fetch_add(1, std::memory_order_relaxed);
    const auto ns = static_cast<uint64_t>(latency_ns < 0 ? 0 : latency_ns);
    uint64_t seen = max_ns_.load(std::memory_order_relaxed);
    while (ns > seen && !max_ns_.compare_exchange_weak(seen, ns, std::memory_order_relaxed)) {
    }
  }

  uint64_t count() const {
    uint64_t n = 0;
    for (const auto& b : bins_) n += b.load(std::memory_order_relaxed);
    return n;
  }

  /// The smallest bin edge (µs, upper end of the bin) below which a fraction q of the samples lie;
  /// 0 with no samples. A value in the overflow bin reads kMaxLatencyUs.
  double percentile_us(double q) const {
    const uint64_t n = count();
    if (n == 0) return 0.0;
    const auto rank = static_cast<uint64_t>(q * static_cast<double>(n - 1));
    uint64_t seen = 0;
    for (size_t i = 0; i < bins_.size(); ++i) {
      seen += bins_[i].load(std::memory_order_relaxed);
      if (seen > rank) return static_cast<double>(i + 1);
    }
    return static_cast<double>(kMaxLatencyUs);
  }

  double max_us() const { return static_cast<double>(max_ns_.load(std::memory_order_relaxed)) * 1e-3; }

 private:
  std::array<std::atomic<uint64_t>, kMaxLatencyUs + 1> bins_{};
  std::atomic<uint64_t> max_ns_{0};
};

}  // namespace forcefield::service
